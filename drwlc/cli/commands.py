"""`drwlc export` (a checkpoint as ONNX), `drwlc score` (a model on the test sets, as evaluate scores
it) and `drwlc summary` (the headline numbers of evaluate)."""

from __future__ import annotations

import sys
from pathlib import Path

from drwlc.core.errors import InputError


def export(args) -> int:
    """Write a checkpoint as ONNX (`drwlc.detr.onnx`)."""
    from drwlc.detr.onnx import export_checkpoint

    if not Path(args.model).is_file():
        raise InputError(f"{args.model}: model checkpoint not found")
    export_checkpoint(args.model, args.onnx)
    print(f"{args.model} -> {args.onnx}", file=sys.stderr)
    return 0


def summary(args) -> int:
    """Print the headline numbers of an evaluate run and where the rest lives; with
    --markdown, the README's results table (`drwlc.evaluation.docs_tables`)."""
    from drwlc.core.io import read_json
    from drwlc.evaluation.tables import summary_table

    path = Path(args.metrics)
    metrics = read_json(path, "metrics file", "run `dvc repro` first")
    if args.markdown:
        from drwlc.evaluation.docs_tables import tables, watch_strategy

        print(tables(metrics, watch_strategy(args.params))["at-a-glance"])
        return 0
    print(summary_table(metrics))
    print(f"\nErrors in degrees. Headline: `dvc metrics show`; every metric: `dvc metrics show {path}`; "
          "tables with the paper's numbers: reports/tables.md, docs/results.md; figures: reports/evaluate/.")
    return 0


SCORE_KEYS = ("map", "ap50", "ap50_small", "ap50_medium", "ap50_large", "theta_mean_deg", "theta_median_deg",
              "phi_mean_deg", "phi_median_deg", "ms_per_image",
              "top1_recall_15deg")


def score(args) -> int:
    """Score one checkpoint on test sets as evaluate scores a model (no refinement; params.yaml's
    `evaluate` section, or its defaults without the file): a line a set, and with --out every
    metric as JSON ({set: {metric: value}})."""
    from drwlc.core.config import from_params
    from drwlc.core.io import load_params, write_json
    from drwlc.detr.inference import load_model
    from drwlc.evaluation.config import EvaluateConfig
    from drwlc.evaluation.scoring import evaluate_model
    from drwlc.evaluation.sets import load_coco_set

    section = load_params(args.params).get("evaluate") if Path(args.params).is_file() else None
    cfg = from_params(EvaluateConfig, section, "evaluate", file=str(args.params), strict=True)

    if not Path(args.model).is_file():
        raise InputError(f"{args.model}: model checkpoint not found")
    test = Path(args.test)
    for name in args.sets:
        if not (test / name / "annotations.json").is_file():
            raise InputError(f"{test / name / 'annotations.json'}: test set not found (run the testsets stage)")
    model = load_model(args.model)
    out = {}
    for name in args.sets:
        metrics, _ = evaluate_model(model, load_coco_set(name, test / name), cfg.score_threshold, cfg.top_k,
                                    detection=cfg.detection)
        out[name] = metrics
        shown = ", ".join(f"{k} {metrics[k]:.3f}" for k in SCORE_KEYS if metrics.get(k) is not None)
        print(f"{args.model} {name}: {shown}")
    if args.out:
        write_json(args.out, out)
    return 0

