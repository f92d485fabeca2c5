"""Score one DETR-DR checkpoint on the test sets, as evaluate scores a model (no refinement).

    python benchmarks/score_model.py MODEL [--test data/test] [--sets clean scenes]

For a variant of learn run outside DVC, e.g. with a params file of its own:
``python stages/learn.py --params my_params.yaml --labels data/labels/labels.json --watch data/watch
--out /tmp/variant --resume-dir /tmp/variant_resume --reports /tmp/variant_reports``, then
``python benchmarks/score_model.py /tmp/variant/model.pt``. Prints one line a set: mAP, AP50 and
the theta / phi errors (mean and median, degrees) of the best query of each image and its top-1, 3, 5
recall at 15 degrees (`drwlc.metrics.topk_recall`).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from drwlc.detr.inference import DEFAULT_TOP_K, load_model  # noqa: E402
from drwlc.evaluate import evaluate_model, load_coco_set  # noqa: E402

KEYS = ("map", "ap50", "theta_mean_deg", "theta_median_deg", "phi_mean_deg", "phi_median_deg", "top1_recall_15deg",
        "top3_recall_15deg", "top5_recall_15deg")


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("model", type=Path)
    ap.add_argument("--test", type=Path, default=Path("data/test"))
    ap.add_argument("--sets", nargs="+", default=["clean", "scenes"])
    ap.add_argument("--batch-size", type=int, default=32)
    ap.add_argument("--score-threshold", type=float, default=0.05, help="evaluate.score_threshold")
    args = ap.parse_args(argv)
    model = load_model(args.model)
    for name in args.sets:
        metrics, _ = evaluate_model(model, load_coco_set(name, args.test / name), args.batch_size, args.score_threshold, DEFAULT_TOP_K)
        shown = ", ".join(f"{k} {metrics[k]:.3f}" for k in KEYS if metrics.get(k) is not None)
        print(f"{args.model} {name}: {shown}")


if __name__ == "__main__":
    main()
