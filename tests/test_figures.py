"""evaluate's plots of many models on many sets: a panel a set, a colour a model, accuracy curves."""

from __future__ import annotations

import matplotlib.image
import numpy as np
import pytest

from drwlc.evaluation.figures import accuracy_curve, error_curves, model_colours, pr_figure


def test_accuracy_curve_counts_missed_objects_as_never_within():
    # Three found objects (errors 1, 2 and 10 degrees) of four: the fourth was not found.
    x, share, area = accuracy_curve([10.0, 1.0, 2.0], total=4, max_deg=10.0, points=1001)
    assert x[0] == 0.0 and x[-1] == 10.0
    assert share[0] == 0.0 and share[np.searchsorted(x, 1.0)] == 0.25 and share[np.searchsorted(x, 5.0)] == 0.5
    assert share[-1] == 0.75  # never 1: the missed object is never within any threshold
    # The step curve's area: 0.25 over [1, 2), 0.5 over [2, 10), normalised by the range.
    assert area == pytest.approx((0.25 * 1 + 0.5 * 8) / 10, abs=2e-3)
    assert accuracy_curve([0.0, 0.0], total=2, max_deg=30.0)[2] == pytest.approx(1.0)  # every object exact
    assert accuracy_curve([50.0], total=1, max_deg=30.0)[2] == 0.0                     # none within the range


def _rows(rng):
    rows = []
    for model, spread in (("check", 8.0), ("refined", 2.0)):
        for set_name in ("clean", "photos"):
            for _ in range(40):
                theta_err, phi_err = np.abs(rng.normal(0, spread, 2))
                rows.append({"model": model, "set": set_name, "theta": 0.0, "phi": 0.0,
                             "theta_err": float(theta_err), "phi_err": float(phi_err)})
    rows.append({"model": "learn", "set": "photos", "theta": 0.0, "phi": 0.0, "theta_err": 3.0, "phi_err": 1.0})
    return rows


def test_error_curves_draw_a_panel_a_set_and_give_each_curves_area(tmp_path):
    rows = _rows(np.random.default_rng(0))
    path = tmp_path / "errors.png"
    areas = error_curves(rows, path)
    # One curve a (model, set) that has rows, for theta and phi; learn has none on clean.
    angles = ("theta", "phi")
    assert set(areas) == {(m, s, a) for m in ("check", "refined") for s in ("clean", "photos") for a in angles} \
        | {("learn", "photos", a) for a in angles}
    assert all(areas[("refined", s, a)] > areas[("check", s, a)] for s in ("clean", "photos") for a in ("theta", "phi"))
    # learn's one object at 3 of 30 degrees theta, 1 of 15 phi: within from there on.
    assert areas[("learn", "photos", "theta")] == pytest.approx(0.9, abs=0.01)
    assert areas[("learn", "photos", "phi")] == pytest.approx(14 / 15, abs=0.01)
    error_curves([r for r in rows if r["set"] == "clean"], tmp_path / "one.png")
    (h2, w2), (h1, w1) = (matplotlib.image.imread(p).shape[:2] for p in (path, tmp_path / "one.png"))
    assert h2 == h1 and w2 > 1.5 * w1  # a column a set

    # Of every object in the set: 40 found of 80 halves every share and area.
    halved = error_curves(rows, path, totals={(m, s): 80 for m in ("check", "refined") for s in ("clean", "photos")})
    assert halved[("check", "clean", "theta")] == pytest.approx(areas[("check", "clean", "theta")] / 2)
    assert halved[("learn", "photos", "theta")] == areas[("learn", "photos", "theta")]  # no total given: its rows


def test_a_model_keeps_its_colour_in_every_panel_and_pr_figure_draws(tmp_path):
    assert model_colours(["learn", "check", "refined"]) == {"learn": "C0", "check": "C1", "refined": "C2"}
    recall = np.linspace(0, 1, 11)
    curves = {f"{m}/{s}": (recall, 1.0 - recall * k) for k, m in ((0.5, "learn"), (0.1, "check"))
              for s in ("clean", "scenes", "shadows")}
    pr_figure(curves, tmp_path / "pr.png")
    pr_figure({k: v for k, v in curves.items() if k.endswith("/clean")}, tmp_path / "one.png")
    (h3, w3), (h1, w1) = (matplotlib.image.imread(tmp_path / p).shape[:2] for p in ("pr.png", "one.png"))
    assert h3 == h1 and w3 > 2.2 * w1  # a panel a set, in one row
