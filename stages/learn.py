"""DVC stage `learn`: train DETR-DR on the watch renders and their labels into data/learn/.

    python stages/learn.py [--params params.yaml] [--labels data/labels/labels.json]
                           [--watch data/watch] [--out data/learn] [--resume-dir .cache/learn]
                           [--reports reports/learn] [--eval data/test/clean] [--no-eval] [--no-progress]

Trains into .cache/learn/model.pt (atomically, every learn.checkpoint_every steps; a
run that finds a checkpoint of the same parameters and labels resumes from it, so an
interrupted `dvc repro`, which removes data/learn first, picks up where it stopped) and
copies the finished model to data/learn/model.pt. Also writes the dvclive curves under
reports/learn/live and reports/learn/metrics.json: the last loss terms, the training
time and, unless --no-eval, a quick score on the clean test set, the best query an
image (the evaluate stage's full report comes later).
"""

from __future__ import annotations

import argparse
import os
import shutil
import time
from pathlib import Path

from drwlc.cli_support import run_stage, section
from drwlc.coco import read_labels
from drwlc.io import load_params, write_json


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--params", default="params.yaml")
    ap.add_argument("--labels", default="data/labels/labels.json", help="label_boxes' COCO labels")
    ap.add_argument("--watch", default="data/watch", help="the folder the labels' image paths are relative to")
    ap.add_argument("--out", default="data/learn")
    ap.add_argument("--resume-dir", default=".cache/learn",
                    help="where the checkpoints are written while training (DVC removes data/learn before a run)")
    ap.add_argument("--reports", default="reports/learn")
    ap.add_argument("--eval", default="data/test/clean", help="COCO test set scored after training")
    ap.add_argument("--no-eval", action="store_true")
    ap.add_argument("--no-progress", action="store_true")
    args = ap.parse_args(argv)

    # Lazy: torch only once the arguments are good.
    from drwlc.detr.criterion import LOSS_TERMS
    from drwlc.detr.data import render_meta
    from drwlc.detr.train import launch, read_checkpoint, resolve_config

    cfg = resolve_config(section(load_params(args.params), "learn", args.params))
    labels = read_labels(args.labels)
    meta = render_meta(labels, args.watch)
    resume = Path(args.resume_dir) / "model.pt"
    started = time.time()
    summary = launch(cfg, args.labels, args.watch, resume, live_dir=Path(args.reports) / "live",
                     progress=not args.no_progress, meta=meta)
    seconds = time.time() - started
    # Under torchrun (nproc > 1) the processes return nothing here: read the checkpoint.
    summary = summary or {"step": int(read_checkpoint(resume)["step"])}
    checkpoint = Path(args.out) / "model.pt"
    checkpoint.parent.mkdir(parents=True, exist_ok=True)
    tmp = checkpoint.with_name(".model.pt.tmp")
    shutil.copyfile(resume, tmp)
    os.replace(tmp, checkpoint)
    metrics = {"steps": summary["step"], "train_seconds": round(seconds, 1), "n_train_images": len(labels["images"]),
               **{f"final_{k}": v for k, v in summary.items() if k == "loss" or k in LOSS_TERMS}}
    if not args.no_eval:
        metrics.update(quick_score(checkpoint, Path(args.eval), cfg["threads"]))
    write_json(Path(args.reports) / "metrics.json", metrics)
    print(f"learn: {summary['step']} steps in {seconds:.0f} s -> {checkpoint}")
    return 0


def quick_score(checkpoint: Path, test_dir: Path, threads: int = 0) -> dict:
    """drwlc.metrics.score of the trained model on a COCO test set, keys prefixed ``clean_``."""
    import torch

    from drwlc.detr.inference import load_model, predict_coco_set
    from drwlc.metrics import score

    if threads:  # as in training: more threads than free cores make a shared CPU crawl
        torch.set_num_threads(threads)
    test = read_labels(test_dir / "annotations.json")
    started = time.time()
    # The best query an image, as the evaluate stage's default: there is one object to find.
    results = predict_coco_set(load_model(checkpoint), test, test_dir, top_k=1)
    scored = score(test, results)
    return {**{f"clean_{k}": v for k, v in scored.items()}, "clean_predict_seconds": round(time.time() - started, 1)}


if __name__ == "__main__":
    run_stage(main)
