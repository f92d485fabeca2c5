"""How well refinement chooses among its candidates: the choice made, other rules, and a perfect one.

    python benchmarks/refine_choice.py reports/refine/benchmark.json [--test data/test]
                                       [--margins 0.05 0.02 0] [--symmetry N]
                                       [--scores robust "robust+0.5*census" ...] [--margin 0.02]

Reads the `--out` of benchmarks/refine.py (each image's candidates: every start that reached
the fine levels, with its refined pose and its final scores; run it with ``--record`` for the
choice features the ``--scores`` sums read) and the sets' annotations, and
prints a line a set: theta's mean (median) error in degrees for each rule. ``margin M``: the
refiner's own rule (`refine.switch_margin` M: a later candidate replaces the best so far only
when its robust score is higher by M; at the run's own margin it is the run's choice);
``ncc``: the highest raw-colour NCC; each of ``--scores``: a weighted sum of a candidate's
recorded scores and features (``robust+0.5*census-0.2*edges``: `drwlc.refine.robust.choice_features`,
``template``: the template match at its viewpoint), chosen by the refiner's rule at ``--margin``
and kept only if it beats the unrefined pose's sum; ``oracle``: the candidate nearest the
truth in theta, what a perfect score would choose if theta were all; ``oracle rotation``: the
candidate of least rotation error (its theta can be farther: a candidate with the right theta
and a wrong elevation or roll is no better a pose). Each cell: theta's mean (median) and the
rotation error's median, in degrees. A chosen candidate whose score does not beat the unrefined pose's
falls back to it, as the refiner's kept rule does. The rotation error needs the candidates'
R (recorded since the choice features; older outputs print theta only).
"""

from __future__ import annotations

import argparse
import json
import re
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from drwlc.poses import rotation_error_deg, symmetric_theta_error  # noqa: E402


def by_margin(margin: float):
    def choose(candidates: list[dict]) -> dict:
        best = None
        for c in candidates:
            if best is None or c["robust"] > best["robust"] + margin:
                best = c
        return best
    return choose


def weighted_sum(text: str):
    """``"robust+0.5*census-0.2*edges"`` -> a function of a candidate's record: that sum."""
    text = text.replace(" ", "")
    parts = re.findall(r"([+-]?)((?:\d+\.?\d*(?:e[+-]?\d+)?)\*)?([a-z_]+)", text)
    if not parts or "".join(f"{s}{w}{n}" for s, w, n in parts).lstrip("+") != text.lstrip("+"):
        raise SystemExit(f"--scores {text}: read as [+-][WEIGHT*]NAME terms, e.g. robust+0.5*census")
    terms = [((-1.0 if sign == "-" else 1.0) * (float(w[:-1]) if w else 1.0), name) for sign, w, name in parts]
    return lambda c: sum(w * float(c.get(name, 0.0)) for w, name in terms)


def by_score(value, margin: float):
    """The refiner's rule with `value` as the score: a later candidate replaces the best so far
    only when it scores `margin` higher."""
    def choose(candidates: list[dict]) -> dict:
        best = None
        for c in candidates:
            if best is None or value(c) > value(best) + margin:
                best = c
        return best
    choose.value = value
    return choose


def rules(margins, scores=(), margin: float = 0.02) -> dict:
    out = {f"margin {m:g}": by_margin(m) for m in margins}
    out["ncc"] = lambda cs: max(cs, key=lambda c: c["ncc"])
    for text in scores:
        out[text] = by_score(weighted_sum(text), margin)
    return out


def rotation_error(record: dict, ann: dict) -> float:
    """A candidate's rotation error (degrees) against the annotation's R; nan where either has none."""
    if "R" not in record or "R" not in ann:
        return float("nan")
    return float(rotation_error_deg(np.reshape(record["R"], (3, 3)), np.reshape(ann["R"], (3, 3))))


def set_errors(images: list[dict], truth: dict, choose, symmetry=None) -> np.ndarray:
    """(theta error, rotation error) (n, 2) of `choose`'s pick on each refined image (the
    unrefined pose where it falls back), degrees."""
    errors = []
    for im in images:
        scores = im.get("scores") or {}
        candidates = scores.get("candidates") or []
        if not candidates or im.get("theta_after") is None:
            continue
        ann = truth[int(im["image_id"])]
        theta = lambda c: float(symmetric_theta_error(c["theta"], ann["theta"], symmetry))  # noqa: E731
        if choose in (None, "rotation"):  # the oracles
            pick = min(candidates, key=theta if choose is None else lambda c: rotation_error(c, ann))
            errors.append((theta(pick), rotation_error(pick, ann)))
            continue
        pick = choose(candidates)
        value = getattr(choose, "value", lambda c: c["robust"])
        if value(pick) > value(scores["start"]):
            errors.append((theta(pick), rotation_error(pick, ann)))
        else:
            errors.append((im["theta_before"], rotation_error(scores["start"], ann)))
    return np.asarray(errors, np.float64).reshape(-1, 2)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("results", help="benchmarks/refine.py's --out")
    ap.add_argument("--test", default="data/test")
    ap.add_argument("--margins", type=float, nargs="+", default=[0.05, 0.02, 0.0])
    ap.add_argument("--symmetry", default=None, help="theta modulo this (capture.symmetry)")
    ap.add_argument("--scores", nargs="*", default=[], help="weighted sums of recorded scores to choose by")
    ap.add_argument("--margin", type=float, default=0.02, help="the switch margin of the --scores rules")
    args = ap.parse_args(argv)
    doc = json.loads(Path(args.results).read_text())
    symmetry = int(args.symmetry) if args.symmetry and args.symmetry.isdigit() else args.symmetry
    for name, images in doc.get("images", {}).items():
        labels = json.loads((Path(args.test) / name / "annotations.json").read_text())
        truth = {int(a["image_id"]): a for a in labels["annotations"]}
        cells = []
        posed = any("R" in (im.get("scores") or {}).get("start", {}) for im in images)
        oracles = [("oracle", None)] + ([("oracle rotation", "rotation")] if posed else [])
        for label, choose in [*rules(args.margins, args.scores, args.margin).items(), *oracles]:
            e = set_errors(images, truth, choose, symmetry)
            rot = "" if np.isnan(e[:, 1]).all() else f" rot {np.nanmedian(e[:, 1]):.2f}"
            cells.append(f"{label} {e[:, 0].mean():.2f} ({np.median(e[:, 0]):.2f}){rot}" if len(e) else f"{label} -")
        print(f"{name}: " + " | ".join(cells))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
