"""How well refinement chooses among its candidates: the choice made, other rules, and a perfect one.

    python benchmarks/refine_choice.py reports/refine/benchmark.json [--test data/test]
                                       [--margins 0.05 0.02 0] [--symmetry N]

Reads the `--out` of benchmarks/refine.py (each image's candidates: every start that reached
the fine levels, with its refined theta and its final scores) and the sets' annotations, and
prints a line a set: theta's mean (median) error in degrees for each rule. ``margin M``: the
refiner's own rule (`refine.switch_margin` M: a later candidate replaces the best so far only
when its robust score is higher by M; at the run's own margin it is the run's choice);
``ncc``: the highest raw-colour NCC; ``oracle``: the candidate nearest the truth, what a
perfect score would choose. A chosen candidate whose score does not beat the unrefined pose's
falls back to it, as the refiner's kept rule does. Only theta is re-scored (the candidates
carry no phi): the question is which start a score picks.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from drwlc.poses import symmetric_theta_error  # noqa: E402


def by_margin(margin: float):
    def choose(candidates: list[dict]) -> dict:
        best = None
        for c in candidates:
            if best is None or c["robust"] > best["robust"] + margin:
                best = c
        return best
    return choose


def rules(margins) -> dict:
    out = {f"margin {m:g}": by_margin(m) for m in margins}
    out["ncc"] = lambda cs: max(cs, key=lambda c: c["ncc"])
    return out


def set_errors(images: list[dict], truth: dict, choose, symmetry=None) -> np.ndarray:
    """Theta errors of `choose`'s pick on each refined image (the unrefined pose where it falls back)."""
    errors = []
    for im in images:
        scores = im.get("scores") or {}
        candidates = scores.get("candidates") or []
        if not candidates or im.get("theta_after") is None:
            continue
        gt = truth[int(im["image_id"])]["theta"]
        if choose is None:  # the oracle
            e = min(float(symmetric_theta_error(c["theta"], gt, symmetry)) for c in candidates)
        else:
            pick = choose(candidates)
            kept = pick["robust"] > scores["start"]["robust"]
            e = float(symmetric_theta_error(pick["theta"], gt, symmetry)) if kept else im["theta_before"]
        errors.append(e)
    return np.asarray(errors, np.float64)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("results", help="benchmarks/refine.py's --out")
    ap.add_argument("--test", default="data/test")
    ap.add_argument("--margins", type=float, nargs="+", default=[0.05, 0.02, 0.0])
    ap.add_argument("--symmetry", default=None, help="theta modulo this (capture.symmetry)")
    args = ap.parse_args(argv)
    doc = json.loads(Path(args.results).read_text())
    symmetry = int(args.symmetry) if args.symmetry and args.symmetry.isdigit() else args.symmetry
    for name, images in doc.get("images", {}).items():
        labels = json.loads((Path(args.test) / name / "annotations.json").read_text())
        truth = {int(a["image_id"]): a for a in labels["annotations"]}
        cells = []
        for label, choose in [*rules(args.margins).items(), ("oracle", None)]:
            e = set_errors(images, truth, choose, symmetry)
            cells.append(f"{label} {e.mean():.2f} ({np.median(e):.2f})" if len(e) else f"{label} -")
        print(f"{name}: " + " | ".join(cells))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
