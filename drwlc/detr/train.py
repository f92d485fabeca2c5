"""The learn stage: DETR-DR trained on the labelled renders, seeded, resumable, alone or under torchrun.

Library use::

    from drwlc.detr.train import run_learn
    run_learn(cfg, labels="data/labels/labels.json", watch="data/watch", out="data/learn",
              resume_dir=".cache/learn", reports="reports/learn")

`train` is one training run into a checkpoint; `launch` runs it in this process or under
torchrun (``nproc`` > 1), which starts this module's command line in each process::

    python -m drwlc.detr.train --config params.yaml --section learn --labels ... --root ... --checkpoint ...

Behaviour:

* Seeded: model initialisation, data order, augmentation and dropout are functions of
  ``seed`` and the step, so a run is repeatable and a resumed run equals an uninterrupted one.
* The checkpoint (`drwlc.training.checkpoint`; model, optimizer, step, RNG state, configs,
  category ids, a fingerprint of the labels and the renders' meta) is written atomically every
  ``checkpoint_every`` steps and at the end, and continued under the one resume policy.
  The final checkpoint is what `drwlc.detr.inference.load_model` reads.
* A non-finite loss or gradient stops training (`NonFiniteLossError`) before anything is
  written: the last checkpoint stays as it was.
* Under torchrun each process takes ``batch_size / world_size`` images of each batch, gloo
  on CPU, nccl on GPU; rank 0 writes the checkpoint, the dvclive logs and the progress bar.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
import tempfile
import time
from dataclasses import replace
from pathlib import Path

import numpy as np
import torch

from drwlc.core.config import from_params, to_dict
from drwlc.core.errors import InputError
from drwlc.core.io import write_json
from drwlc.detr.checkpoint import CHECKPOINT_FORMAT, checkpoint_state, read_model_checkpoint, restore_rng
from drwlc.detr.config import LearnConfig
from drwlc.detr.criterion import LOSS_TERMS, SetCriterion
from drwlc.detr.data import Batches, RenderDataset, render_meta
from drwlc.detr.engine import DetrTask
from drwlc.detr.matcher import HungarianMatcher
from drwlc.detr.model import DETRDR
from drwlc.formats.coco import read_labels
from drwlc.training import trainer
from drwlc.training.checkpoint import clear_resume, discard_finished, json_fingerprint, weights_fingerprint
from drwlc.training.dist import Context, Execution, to_device
from drwlc.training.log import Logger
from drwlc.training.schedule import Schedule, ramp_to_one, released_ramp
from drwlc.training.trainer import seed_all

LOG_KEYS = ("loss",) + LOSS_TERMS


def learn_config(cfg: LearnConfig | dict | None) -> LearnConfig:
    """A LearnConfig as is, or checked from a dict of learn parameters (missing keys: defaults)."""
    return cfg if isinstance(cfg, LearnConfig) else from_params(LearnConfig, cfg or {}, "learn")


def with_gamma_ref(cfg: LearnConfig, labels: dict) -> LearnConfig:
    """`cfg` with a null ``model.gamma_ref`` filled in: the median gamma of the labels (the watch
    renders' distance, which is the rig radius the capture recorded), so the pose code's log
    distance is near 0 whatever the object's size."""
    if cfg.model.gamma_ref is not None:
        return cfg
    gammas = [float(a["gamma"]) for a in labels.get("annotations", []) if a.get("gamma") is not None]
    if not gammas:
        raise InputError("params.yaml: learn.model.gamma_ref is null and the training labels carry no gamma: "
                         "set learn.model.gamma_ref")
    return replace(cfg, model=replace(cfg.model, gamma_ref=float(np.median(gammas))))


def build_criterion(cfg: LearnConfig, num_classes: int) -> SetCriterion:
    return SetCriterion(num_classes, HungarianMatcher.from_config(cfg.matcher), weights=cfg.loss.weights(),
                        eos_coef=cfg.loss.eos_coef, aux=cfg.loss.aux, gamma_ref=cfg.model.gamma_ref)


class LearnTask(DetrTask):
    """DETR-DR on the labelled renders' batches, its pose features' gradient ramped (and gated)."""

    def __init__(self, cfg: LearnConfig, model: DETRDR, net, criterion, optimizer, batches: Batches, ctx: Context,
                 logger: Logger, checkpoint_facts: dict, gate_opened_at: int | None):
        super().__init__(model, net, criterion, optimizer, LOG_KEYS, ctx.device)
        self.cfg, self.loader, self.facts = cfg, batches, checkpoint_facts
        self.logger = logger  # the gate opens on its last window's class loss
        # The step the class-loss gate opened (learn.loss.pose_feature_grad_gate); a checkpoint
        # keeps it so a resumed run ramps as the uninterrupted one would (only when gated: an
        # ungated run's checkpoint stays byte-for-byte what it was).
        self.gate_opened_at = gate_opened_at

    def batches(self, start: int):
        return ((images, [to_device(t, self.device) for t in targets])
                for images, targets in self.loader.from_step(start))

    def gate_state(self) -> dict:
        return {"pose_gate_opened_at": self.gate_opened_at} if self.cfg.loss.pose_feature_grad_gate > 0 else {}

    def losses(self, step: int, batch) -> dict:
        loss, steps = self.cfg.loss, self.cfg.steps
        if loss.pose_feature_grad_gate <= 0:
            feature_grad = ramp_to_one(step, steps, loss.pose_feature_grad, loss.pose_feature_grad_ramp)
        else:
            if self.gate_opened_at is None and self.logger.last.get("ce", float("inf")) < loss.pose_feature_grad_gate:
                self.gate_opened_at = step
            feature_grad = released_ramp(step, steps, loss.pose_feature_grad, loss.pose_feature_grad_ramp,
                                         self.gate_opened_at)
        self.detr.pose_feature_grad = feature_grad
        return super().losses(step, batch)

    def state(self, done: int) -> dict:
        f = self.facts
        return checkpoint_state(self.detr, self.optimizer, done, f["categories"], f["category_ids"], to_dict(self.cfg),
                                f["fingerprint"], f["meta"], **self.gate_state())


def train(config: LearnConfig | dict | None, labels, root, checkpoint, live_dir=None, resume: bool = True,
          stop_at: int | None = None, progress: bool = True, init_from=None, meta: dict | None = None) -> dict:
    """Train DETR-DR; returns a summary {step, last window's loss terms, weights_sha256, seconds, ...}.

    labels: the COCO labels of the renders (a file or its dict); root: the folder its image
    paths are relative to; checkpoint: where the model is written (and resumed from);
    live_dir: the dvclive folder (None: no curves). stop_at: stop after this many steps (the
    schedule still follows ``steps``), to split a run in parts. init_from: a checkpoint whose
    weights start a new run (fine-tuning); ignored when resuming. meta: facts about the
    renders stored in the checkpoint (e.g. the watch camera's ``fov_deg``, ``render_size``);
    a checkpoint of other meta is not resumed.
    """
    cfg = learn_config(config)
    checkpoint = Path(checkpoint)
    started = time.time()
    with Context(Execution.of(cfg), "learn.device") as ctx:
        dataset = RenderDataset(labels, root, cfg.model.input_size, cfg.augment, seed=cfg.seed)
        cfg = cfg.for_images(len(dataset))  # learn.epochs -> steps for this many images
        cfg = with_gamma_ref(cfg, dataset.labels)
        num_classes = len(dataset.category_ids)
        if cfg.model.num_classes != num_classes:
            raise InputError(f"params.yaml: learn.model.num_classes={cfg.model.num_classes} but the labels "
                             f"have {num_classes} categories")
        seed_all(cfg.seed)
        model = DETRDR(cfg.model).to(ctx.device)
        optimizer = torch.optim.AdamW(model.parameters(), lr=cfg.lr, weight_decay=cfg.weight_decay)
        # The renders' camera is part of what the labels mean: another fov is other data.
        fingerprint = json_fingerprint({**dataset.labels, "_meta": dict(meta or {})})
        state = trainer.resume(checkpoint, CHECKPOINT_FORMAT, cfg, fingerprint, "learn", ctx,
                               data="other training labels") if resume else None
        step = 0
        if state is None and init_from is not None:
            init = read_model_checkpoint(init_from, ctx.device)
            if init["model_config"] != model.config or list(init["category_ids"]) != dataset.category_ids:
                raise InputError(f"{init_from}: its model ({init['model_config']}, categories "
                                 f"{init['category_ids']}) does not match learn.model and the labels")
            model.load_state_dict(init["model"])
        if state is not None:
            model.load_state_dict(state["model"])
            optimizer.load_state_dict(state["optimizer"])
            step = int(state["step"])
            restore_rng(state)
        stop = min(cfg.steps, stop_at if stop_at is not None else cfg.steps)
        summary = {"step": step, "checkpoint": str(checkpoint), "resumed_from": step}
        if step >= stop:
            return {**summary, "weights_sha256": weights_fingerprint(model), "seconds": time.time() - started}
        net = ctx.parallel(model, find_unused=not all(cfg.loss.weights().values()))
        criterion = build_criterion(cfg, num_classes).to(ctx.device)
        batches = Batches(dataset, cfg.batch_size, ctx, cfg.seed)
        facts = {"categories": dataset.labels["categories"], "category_ids": dataset.category_ids,
                 "fingerprint": fingerprint, "meta": meta}
        logger = Logger(LOG_KEYS, live_dir, start=step, total=stop, progress=progress, desc="learn",
                        log_every=cfg.log_every, main=ctx.main, resumed=step > 0, epoch_of=batches.epoch_end)
        task = LearnTask(cfg, model, net, criterion, optimizer, batches, ctx, logger, facts,
                         (state or {}).get("pose_gate_opened_at"))
        loop = trainer.Loop("learn", Schedule(cfg.steps, cfg.warmup_steps, cfg.lr_min_ratio),
                            (cfg.lr,) * len(optimizer.param_groups), stop, checkpoint, cfg.checkpoint_every,
                            grad_clip=cfg.grad_clip, seed=cfg.seed,
                            after=f"training stopped, the last checkpoint {checkpoint} was kept (try a lower learn.lr)")
        step = trainer.fit(task, loop, ctx, step, logger)
        ctx.barrier()
        return {**summary, "step": step, **logger.last, "weights_sha256": weights_fingerprint(model),
                "seconds": time.time() - started, **task.gate_state()}


def launch(config: LearnConfig | dict | None, labels, root, checkpoint, live_dir=None, resume: bool = True,
           progress: bool = True, meta: dict | None = None) -> dict | None:
    """`train` in this process when ``nproc`` is 1, else under torchrun with nproc processes
    (the first process's summary comes back through a file)."""
    cfg = learn_config(config)
    nproc = Execution.of(cfg).nproc
    if nproc == 1 or int(os.environ.get("WORLD_SIZE", "1")) > 1:
        return train(cfg, labels, root, checkpoint, live_dir, resume=resume, progress=progress, meta=meta)
    with tempfile.TemporaryDirectory(prefix="drwlc-learn-") as tmp:
        config_path = Path(tmp) / "learn.json"
        config_path.write_text(json.dumps(to_dict(cfg)))
        cmd = [sys.executable, "-m", "torch.distributed.run", "--standalone", "--nproc_per_node",
               str(nproc), "-m", "drwlc.detr.train", "--config", str(config_path),
               "--labels", str(labels), "--root", str(root), "--checkpoint", str(checkpoint)]
        cmd += ["--live-dir", str(live_dir)] if live_dir is not None else []
        cmd += ["--meta", json.dumps(meta)] if meta else []
        cmd += [] if resume else ["--no-resume"]
        cmd += [] if progress else ["--no-progress"]
        summary_path = Path(tmp) / "summary.json"
        rc = subprocess.run(cmd + ["--summary", str(summary_path)]).returncode
        if rc != 0:
            raise InputError(f"learn: training under torchrun with {nproc} processes failed "
                             f"(exit code {rc}); see the messages above")
        return json.loads(summary_path.read_text())


def run_learn(cfg: LearnConfig, labels, watch, out, resume_dir, reports, progress: bool = True) -> dict:
    """The learn stage: train into `resume_dir`/model.pt (DVC removes `out` before a run, so an
    interrupted run resumes from there), copy the finished model to `out`/model.pt, and write
    the curves (`reports`/live) and `reports`/metrics.json; returns the metrics."""
    labels_doc = read_labels(labels)
    meta = render_meta(labels_doc, watch)
    resume = Path(resume_dir) / "model.pt"
    discard_finished(resume, CHECKPOINT_FORMAT, learn_config(cfg).for_images(len(labels_doc["images"])).steps, "learn")
    started = time.time()
    summary = launch(cfg, labels, watch, resume, live_dir=Path(reports) / "live", progress=progress, meta=meta)
    seconds = time.time() - started
    model_path = Path(out) / "model.pt"
    model_path.parent.mkdir(parents=True, exist_ok=True)
    tmp = model_path.with_name(".model.pt.tmp")
    shutil.copyfile(resume, tmp)
    os.replace(tmp, model_path)
    n_images = len(labels_doc["images"])
    # train_epochs: the passes over the training images the steps made (learn.epochs, when set,
    # chose the steps; `LearnConfig.steps_for`), so a table can show the budget of each run.
    metrics = {"steps": summary["step"], "train_seconds": round(seconds, 1), "n_train_images": n_images,
               "train_epochs": round(summary["step"] * cfg.batch_size / max(1, n_images), 3),
               **{f"final_{k}": v for k, v in summary.items() if k in LOG_KEYS}}
    # The step learn.loss.pose_feature_grad_gate opened at, when it did.
    if summary.get("pose_gate_opened_at") is not None:
        metrics["pose_gate_opened_at"] = summary["pose_gate_opened_at"]
    write_json(Path(reports) / "metrics.json", metrics)
    clear_resume(resume_dir)  # the cache serves an interrupted run only (`drwlc.training.checkpoint`)
    return metrics


def _read_config(path: str, section: str | None) -> dict:
    import yaml

    p = Path(path)
    if not p.is_file():
        raise InputError(f"{p}: config file not found")
    try:
        doc = yaml.safe_load(p.read_text()) or {}
    except yaml.YAMLError as e:
        raise InputError(f"{p}: does not parse as YAML or JSON ({e})") from None
    if section:
        if section not in doc:
            raise InputError(f"{p}: has no section {section!r}")
        doc = doc[section]
    if not isinstance(doc, dict):
        raise InputError(f"{p}: expected a mapping of learn parameters")
    return doc


def _read_meta(text: str | None) -> dict | None:
    if not text:
        return None
    try:
        meta = json.loads(text)
    except json.JSONDecodeError as e:
        raise InputError(f"--meta does not parse as JSON ({e})") from None
    if not isinstance(meta, dict):
        raise InputError("--meta must be a JSON object")
    return meta


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(prog="python -m drwlc.detr.train", description=__doc__.split("\n")[0])
    ap.add_argument("--config", help="YAML/JSON file with the learn parameters")
    ap.add_argument("--section", help="section of --config to use (e.g. learn for params.yaml)")
    ap.add_argument("--labels", required=True, help="COCO labels of the renders")
    ap.add_argument("--root", required=True, help="folder the labels' image paths are relative to")
    ap.add_argument("--checkpoint", required=True, help="checkpoint to write and resume from")
    ap.add_argument("--live-dir", help="dvclive folder for the training curves")
    ap.add_argument("--stop-at", type=int, help="stop after this many steps")
    ap.add_argument("--meta", help="JSON object stored in the checkpoint (e.g. {\"fov_deg\": 40})")
    ap.add_argument("--no-resume", action="store_true", help="ignore an existing checkpoint")
    ap.add_argument("--no-progress", action="store_true", help="no progress bar")
    ap.add_argument("--summary", help="the first process writes the run's summary here (JSON)")
    args = ap.parse_args(argv)
    try:
        config = _read_config(args.config, args.section) if args.config else {}
        summary = train(config, args.labels, args.root, args.checkpoint, args.live_dir, resume=not args.no_resume,
                        stop_at=args.stop_at, progress=not args.no_progress, meta=_read_meta(args.meta))
        if args.summary and int(os.environ.get("RANK", "0")) == 0:
            Path(args.summary).write_text(json.dumps(summary))
    except InputError as e:
        if int(os.environ.get("RANK", "0")) == 0:
            print(f"error: {e}", file=sys.stderr)
        sys.exit(2)


if __name__ == "__main__":
    main()
