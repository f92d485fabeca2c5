"""benchmarks/compare_runs.py: the same weights with another config echo are the same; one moved weight is not."""

from __future__ import annotations

import json

import torch

from benchmarks.compare_runs import compare, main


def run(root, weight: float, config: dict, theta: float = 1.5):
    (root / "data/learn").mkdir(parents=True)
    (root / "data/watch").mkdir(parents=True)
    (root / "data/watch/watch.json").write_text('{"size": 64}')
    torch.save({"model": {"w": torch.full((2, 2), weight)}, "config": config}, root / "data/learn/model.pt")
    (root / "reports/evaluate").mkdir(parents=True)
    metrics = {"check": {"clean": {"theta_median_deg": theta, "ms_per_image": 3.0 + weight, "top5": 0.1}}}
    (root / "reports/evaluate/metrics.json").write_text(json.dumps(metrics))
    return root


def test_a_refactor_that_moves_no_weight_compares_the_same(tmp_path):
    old = run(tmp_path / "old", 1.0, {"threads": 1, "steps": 3})
    new = run(tmp_path / "new", 1.0, {"steps": 3})  # a setting gone from the echo: the same weights
    (new / "data/detections").mkdir()  # a stage the change added
    (new / "data/detections/check.json").write_text("[]")
    lines = compare(old, new)
    assert "only in new data/detections" in lines
    assert main([str(old), str(new)]) == 1  # the tables evaluate writes are missing from both
    for root in (old, new):
        for name in ("pose_errors.csv", "pr_curve.csv", "theta_error_hist.csv", "phi_error_hist.csv"):
            (root / "reports/evaluate" / name).write_text("a,b\n")
    assert main([str(old), str(new)]) == 0  # the times differ, which are left out


def test_a_moved_weight_or_number_differs(tmp_path, capsys):
    old = run(tmp_path / "old", 1.0, {})
    moved = run(tmp_path / "moved", 1.0 + 1e-7, {})
    assert any(line.startswith("DIFFERS data/learn/model.pt") for line in compare(old, moved))
    other = run(tmp_path / "other", 1.0, {}, theta=1.6)
    assert any(line.startswith("DIFFERS reports/evaluate/metrics.json") for line in compare(old, other))
    assert not any(line.startswith("DIFFERS reports/evaluate/metrics.json")
                   for line in compare(old, run(tmp_path / "o2", 1.0, {}, theta=1.5)))
    assert main([str(old), str(tmp_path / "none")]) == 2 and "run `make run` there" in capsys.readouterr().err
