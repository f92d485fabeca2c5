"""Training DETR-DR on labelled renders: seeded, resumable, single-process or distributed.

Library use (what the learn stage calls with its params.yaml section)::

    from drwlc.detr.train import launch, train
    train(params["learn"], labels="data/labels/labels.json", root="data/watch",
          checkpoint="data/learn/model.pt", live_dir="reports/learn/live")
    # or, for several processes (re-runs itself under torchrun when nproc > 1):
    launch(params["learn"], labels=..., root=..., checkpoint=..., live_dir=...)

Command line, one process or under torchrun (DistributedDataParallel)::

    python -m drwlc.detr.train --config params.yaml --section learn \\
        --labels data/labels/labels.json --root data/watch \\
        --checkpoint data/learn/model.pt --live-dir reports/learn/live
    torchrun --standalone --nproc_per_node 2 -m drwlc.detr.train --config ... (same)

`--config` is a YAML or JSON file holding the learn parameters (with `--section`,
the named section of it); keys left out take `DEFAULT_CONFIG`'s values.

Behaviour:

* Seeded: model initialisation, data order, augmentation and dropout are functions
  of ``seed`` and the step, so a run is repeatable and a resumed run equals an
  uninterrupted one.
* A checkpoint (model, optimizer, step, RNG state, model and training config,
  category ids, a fingerprint of the labels) is written atomically every
  ``checkpoint_every`` steps and at the end; with ``resume`` (the default) training
  continues from it when it was written with the same parameters (up to
  `EXECUTION_KEYS`) and labels, and starts from scratch, saying why, otherwise.
  The final checkpoint is the model that `drwlc.detr.inference.load_model` reads.
* A non-finite loss or gradient stops training with `NonFiniteLossError`, naming
  the step, before anything is written: the last checkpoint stays as it was.
* Under torchrun each process takes ``batch_size / world_size`` images of each
  batch (a DistributedSampler splits the data), gloo on CPU, nccl on GPU;
  rank 0 writes the checkpoint, the dvclive logs and the progress bar.
* ``device: auto`` takes CUDA where present, else the CPU.
"""

from __future__ import annotations

import argparse
import copy
import io
import json
import math
import os
import random
import subprocess
import sys
import tempfile
import time
from dataclasses import asdict
from pathlib import Path

import numpy as np
import torch
from torch import distributed as dist
from torch.nn.parallel import DistributedDataParallel
from torch.utils.data import DataLoader, DistributedSampler

from drwlc.cli_support import check_range
from drwlc.detr.augment import AugmentConfig
from drwlc.detr.criterion import LOSS_TERMS, SetCriterion
from drwlc.detr.data import RenderDataset, collate
from drwlc.detr.matcher import HungarianMatcher
from drwlc.detr.model import MODEL_DEFAULTS, DETRDR
from drwlc.errors import InputError
from drwlc.io import atomic_write_bytes

CHECKPOINT_FORMAT = "drwlc-detr-dr/1"

# Sized for the 2-core CPU (DESIGN.md): 64 px input (the 128 px renders are resampled
# once, with the augmentation) to an 8 x 8 feature map (stride 8), no dropout, a camera's
# look (`drwlc.effects`) on the clean renders, 4 queries (one object an image; fewer queries, fewer
# duplicates), pose weighted 5 so the shared features learn the viewpoint alongside the
# box instead of after it. One thread: on a shared 2-core machine two threads per
# process oversubscribe the cores and run several times slower.
DEFAULT_CONFIG = {
    "seed": 0,
    "device": "auto",              # auto | cpu | cuda
    "nproc": 1,                    # processes for `launch` (torchrun); 1 on a 2-core CPU
    "threads": 1,                  # CPU threads per process; 0: torch's default (cores / processes)
    "model": {**MODEL_DEFAULTS, "input_size": 64, "channels": [32, 64, 128], "dropout": 0.0,
              "num_queries": 4},  # ~1.3 M parameters
    "steps": 1500,
    "batch_size": 32,              # global batch, split across processes
    "lr": 5e-4,
    "lr_min_ratio": 0.05,          # cosine decay to lr * lr_min_ratio
    "warmup_steps": 50,
    "weight_decay": 1e-4,
    "grad_clip": 0.1,              # max gradient norm, as DETR (0 disables)
    "loss": {"ce": 1.0, "bbox": 5.0, "giou": 2.0, "theta": 5.0, "phi": 5.0, "gamma": 2.0,
             "eos_coef": 0.1, "aux": True},
    "matcher": {"class": 1.0, "bbox": 5.0, "giou": 2.0},
    "augment": {**asdict(AugmentConfig()), "effects": {"exposure_jitter": 0.08, "white_balance_jitter": 0.04,
                                                       "noise_std": 0.008, "blur_sigma": 0.3}},
    "checkpoint_every": 250,
    "log_every": 10,
    "num_workers": 0,
}


class NonFiniteLossError(InputError):
    """The loss or the gradient became NaN or infinite; the last checkpoint was kept."""


# ----------------------------------------------------------------------------- config

def resolve_config(config: dict | None, prefix: str = "learn") -> dict:
    """DEFAULT_CONFIG updated by `config` (nested), checked; unknown keys are errors."""
    cfg = copy.deepcopy(DEFAULT_CONFIG)
    _merge(cfg, config or {}, prefix)
    _validate(cfg, prefix)
    return cfg


def _merge(base: dict, update: dict, prefix: str) -> None:
    for key, value in update.items():
        if key not in base:
            raise InputError(f"params.yaml: {prefix}.{key} is not a known parameter "
                             f"(known: {', '.join(sorted(base))})")
        if isinstance(base[key], dict):
            if not isinstance(value, dict):
                raise InputError(f"params.yaml: {prefix}.{key} must be a mapping")
            _merge(base[key], value, f"{prefix}.{key}")
        else:
            base[key] = value


def _validate(cfg: dict, p: str) -> None:
    check_range(f"{p}.seed", cfg["seed"], 0, 2**31 - 1, kind=int)
    if cfg["device"] not in ("auto", "cpu", "cuda"):
        raise InputError(f"params.yaml: {p}.device={cfg['device']!r} must be auto, cpu or cuda")
    check_range(f"{p}.nproc", cfg["nproc"], 1, 256, kind=int)
    check_range(f"{p}.threads", cfg["threads"], 0, 1024, kind=int)
    check_range(f"{p}.steps", cfg["steps"], 1, math.inf, kind=int)
    check_range(f"{p}.batch_size", cfg["batch_size"], 1, math.inf, kind=int)
    check_range(f"{p}.lr", cfg["lr"], 0.0, math.inf)
    check_range(f"{p}.lr_min_ratio", cfg["lr_min_ratio"], 0.0, 1.0)
    check_range(f"{p}.warmup_steps", cfg["warmup_steps"], 0, math.inf, kind=int)
    check_range(f"{p}.weight_decay", cfg["weight_decay"], 0.0, math.inf)
    check_range(f"{p}.grad_clip", cfg["grad_clip"], 0.0, math.inf)
    check_range(f"{p}.checkpoint_every", cfg["checkpoint_every"], 1, math.inf, kind=int)
    check_range(f"{p}.log_every", cfg["log_every"], 1, math.inf, kind=int)
    check_range(f"{p}.num_workers", cfg["num_workers"], 0, 64, kind=int)
    m = cfg["model"]
    check_range(f"{p}.model.input_size", m["input_size"], 16, 4096, kind=int)
    stride = 2 ** len(m["channels"] or [])
    if m["input_size"] % stride:
        raise InputError(f"params.yaml: {p}.model.input_size={m['input_size']} must be a multiple of the "
                         f"backbone's stride {stride} (2 ^ len(model.channels))")
    for key in ("d_model", "nhead", "enc_layers", "dec_layers", "ffn_dim", "num_queries", "num_classes"):
        check_range(f"{p}.model.{key}", m[key], 0 if key == "enc_layers" else 1, math.inf, kind=int)
    if m["d_model"] % m["nhead"] or m["d_model"] % 4:
        raise InputError(f"params.yaml: {p}.model.d_model={m['d_model']} must be a multiple of 4 "
                         f"and of model.nhead={m['nhead']}")
    check_range(f"{p}.model.dropout", m["dropout"], 0.0, 0.9)
    check_range(f"{p}.model.gamma_ref", m["gamma_ref"], 1e-6, math.inf)
    if not m["channels"] or not all(isinstance(c, int) and c > 0 for c in m["channels"]):
        raise InputError(f"params.yaml: {p}.model.channels={m['channels']!r} must be positive integers")
    for key in LOSS_TERMS + ("eos_coef",):
        check_range(f"{p}.loss.{key}", cfg["loss"][key], 0.0, math.inf)
    if not any(cfg["loss"][k] for k in LOSS_TERMS):
        raise InputError(f"params.yaml: {p}.loss: every loss weight is 0")
    for key in ("class", "bbox", "giou"):
        check_range(f"{p}.matcher.{key}", cfg["matcher"][key], 0.0, math.inf)
    if not any(cfg["matcher"].values()):
        raise InputError(f"params.yaml: {p}.matcher: every matching cost is 0")
    AugmentConfig.from_dict(cfg["augment"], f"{p}.augment")


# ----------------------------------------------------------------------------- processes

class Context:
    """Where this process runs: rank, world size, device."""

    def __init__(self, device_pref: str, threads: int = 0):
        self.threads = threads
        self.world = int(os.environ.get("WORLD_SIZE", "1"))
        self.rank = int(os.environ.get("RANK", "0"))
        self.local_rank = int(os.environ.get("LOCAL_RANK", "0"))
        self.device = resolve_device(device_pref, self.local_rank)
        self.distributed = self.world > 1

    def __enter__(self) -> "Context":
        self._threads_before = torch.get_num_threads()
        if self.threads:
            torch.set_num_threads(self.threads)
        elif self.distributed and self.device.type == "cpu":
            local_world = int(os.environ.get("LOCAL_WORLD_SIZE", str(self.world)))
            torch.set_num_threads(max(1, (os.cpu_count() or 1) // local_world))
        if self.distributed and not dist.is_initialized():
            if self.device.type == "cuda":
                torch.cuda.set_device(self.device)
            dist.init_process_group("nccl" if self.device.type == "cuda" else "gloo")
        return self

    def __exit__(self, *exc) -> None:
        torch.set_num_threads(self._threads_before)
        if self.distributed and dist.is_initialized():
            dist.destroy_process_group()

    @property
    def main(self) -> bool:
        return self.rank == 0

    def all_mean(self, x: torch.Tensor) -> torch.Tensor:
        if self.distributed:
            x = x.clone()
            dist.all_reduce(x)
            x /= self.world
        return x


def resolve_device(pref: str, local_rank: int = 0) -> torch.device:
    if pref == "cpu" or (pref == "auto" and not torch.cuda.is_available()):
        return torch.device("cpu")
    if not torch.cuda.is_available():
        raise InputError("params.yaml: learn.device=cuda but no CUDA device is available")
    return torch.device("cuda", local_rank % torch.cuda.device_count())


def weights_fingerprint(model: torch.nn.Module) -> str:
    """SHA-256 of the model's parameters and buffers, to compare runs and processes."""
    import hashlib

    h = hashlib.sha256()
    for name, tensor in sorted(model.state_dict().items()):
        h.update(name.encode())
        h.update(tensor.detach().cpu().contiguous().numpy().tobytes())
    return h.hexdigest()


def step_seed(seed: int, step: int, rank: int) -> int:
    """The torch seed of one training step in one process (dropout draws)."""
    return int(np.random.SeedSequence([seed, step, rank]).generate_state(1)[0])


# ----------------------------------------------------------------------------- schedule, data

def learning_rate(cfg: dict, step: int) -> float:
    """Linear warmup, then cosine decay to lr * lr_min_ratio at the last step."""
    lr, warm, total = cfg["lr"], cfg["warmup_steps"], cfg["steps"]
    if step < warm:
        return lr * (step + 1) / warm
    t = min(1.0, (step - warm) / max(1, total - warm))
    floor = lr * cfg["lr_min_ratio"]
    return floor + (lr - floor) * 0.5 * (1.0 + math.cos(math.pi * t))


class Batches:
    """Batches of (index, epoch) keys for each step, from a DistributedSampler per epoch."""

    def __init__(self, dataset: RenderDataset, batch_size: int, ctx: Context, seed: int, num_workers: int):
        if batch_size % ctx.world:
            raise InputError(f"params.yaml: learn.batch_size={batch_size} is not divisible by the "
                             f"{ctx.world} processes")
        self.dataset, self.per_rank, self.num_workers = dataset, batch_size // ctx.world, num_workers
        self.sampler = DistributedSampler(dataset, num_replicas=ctx.world, rank=ctx.rank, shuffle=True,
                                          seed=seed, drop_last=True)
        self.steps_per_epoch = len(self.sampler) // self.per_rank
        if self.steps_per_epoch == 0:
            raise InputError(f"params.yaml: learn.batch_size={batch_size} is larger than the "
                             f"{len(dataset)} training images")

    def from_step(self, step: int):
        """Yield (images, targets) for steps step, step + 1, ... without end."""
        epoch, offset = divmod(step, self.steps_per_epoch)
        while True:
            self.sampler.set_epoch(epoch)
            idx = list(self.sampler)
            keys = [[(i, epoch) for i in idx[b * self.per_rank:(b + 1) * self.per_rank]]
                    for b in range(offset, self.steps_per_epoch)]
            if self.num_workers:
                yield from DataLoader(self.dataset, batch_sampler=keys, collate_fn=collate,
                                      num_workers=self.num_workers)
            else:
                for batch in keys:
                    yield collate([self.dataset[k] for k in batch])
            epoch, offset = epoch + 1, 0


# ----------------------------------------------------------------------------- checkpoints

def save_checkpoint(path: Path, model: DETRDR, optimizer, step: int, cfg: dict, category_ids, categories,
                    fingerprint: str, meta: dict | None = None) -> None:
    """Write the checkpoint atomically (temporary file, then rename).

    ``meta`` describes the training renders (e.g. ``fov_deg``, ``render_size``): what
    inference needs to read gamma for another camera (`drwlc.cli.gamma_scale`).
    """
    state = {
        "format": CHECKPOINT_FORMAT,
        "model": model.state_dict(),
        "optimizer": optimizer.state_dict(),
        "step": step,
        "rng": {"torch": torch.get_rng_state(), "python": random.getstate()},
        "model_config": model.config,
        "category_ids": list(category_ids),
        "categories": categories,
        "config": cfg,
        "data_fingerprint": fingerprint,
        "meta": dict(meta or {}),
    }
    buf = io.BytesIO()
    torch.save(state, buf)
    atomic_write_bytes(path, buf.getvalue())


def read_checkpoint(path: str | os.PathLike, map_location="cpu") -> dict:
    """Read a DETR-DR checkpoint; InputError if missing, unreadable or of another format."""
    path = Path(path)
    if not path.is_file():
        raise InputError(f"{path}: checkpoint not found")
    try:
        state = torch.load(path, map_location=map_location, weights_only=True)
    except Exception as e:  # torch raises many types for a damaged file
        raise InputError(f"{path}: not a readable checkpoint ({type(e).__name__}: {str(e).splitlines()[0]})") from None
    if not isinstance(state, dict) or state.get("format") != CHECKPOINT_FORMAT:
        raise InputError(f"{path}: not a DETR-DR checkpoint (format {CHECKPOINT_FORMAT})")
    return state


# Parameters that change how a run executes, not what it computes: a checkpoint written
# under other values of these is still resumed. Raising `steps` continues a finished run;
# a checkpoint past `steps` is not resumed (a longer run is not this run's result).
EXECUTION_KEYS = ("device", "nproc", "threads", "num_workers", "checkpoint_every", "log_every", "steps")


def data_fingerprint(labels: dict) -> str:
    """SHA-256 of the training labels (images, boxes, poses, categories)."""
    import hashlib

    return hashlib.sha256(json.dumps(labels, sort_keys=True).encode()).hexdigest()


def resume_mismatch(state: dict, cfg: dict, fingerprint: str) -> str | None:
    """Why a checkpoint cannot be resumed under cfg and these labels, or None if it can."""
    old = state.get("config") or {}
    for key, value in cfg.items():
        if key in EXECUTION_KEYS or old.get(key) == value:
            continue
        if isinstance(value, dict) and isinstance(old.get(key), dict):
            sub = next(k for k in value if old[key].get(k) != value[k]) if any(
                old[key].get(k) != value[k] for k in value) else None
            if sub is not None:
                return f"learn.{key}.{sub}={old[key].get(sub)!r} (now {value[sub]!r})"
        return f"learn.{key}={old.get(key)!r} (now {value!r})"
    if state.get("data_fingerprint") != fingerprint:
        return "other training labels"
    if int(state.get("step", 0)) > cfg["steps"]:  # a longer run is not this run's result
        return f"{int(state['step'])} steps (now learn.steps={cfg['steps']})"
    return None


# ----------------------------------------------------------------------------- logging

class Logger:
    """Window means of the loss terms to dvclive (rank 0) and the progress bar; `keys` name the
    terms (learn's by default; the check stage passes its own)."""

    KEYS = ("loss",) + LOSS_TERMS

    def __init__(self, ctx: Context, live_dir, resumed: bool, start: int, total: int, progress: bool,
                 cfg: dict | None = None, keys: tuple[str, ...] | None = None, desc: str = "learn"):
        self.main = ctx.main
        self.keys = tuple(keys or self.KEYS)
        self.total = total
        self.live = None
        self.window: list[torch.Tensor] = []
        self.epoch_sum, self.epoch_n = None, 0
        self.last: dict = {}
        if self.main and live_dir is not None:
            from dvclive import Live
            # No log_params: the parameters are params.yaml's (and the checkpoint's), and a
            # second copy in the live folder would be an undeclared stage output.
            self.live = Live(dir=str(live_dir), resume=resumed, save_dvc_exp=False, dvcyaml=None)
        self.bar = None
        if self.main and progress:
            from tqdm import tqdm
            self.bar = tqdm(total=total, initial=start, desc=desc, unit="step", dynamic_ncols=True,
                            mininterval=1.0)

    def step(self, step: int, values: torch.Tensor, lr: float, log_every: int,
             end_of_epoch: int | None = None) -> None:
        """values: (len(keys),) means over processes of this step's terms (0 for unused terms)."""
        self.window.append(values)
        self.epoch_sum = values if self.epoch_sum is None else self.epoch_sum + values
        self.epoch_n += 1
        if self.bar is not None:
            self.bar.update(1)
        # The last step always logs, so a short run still has a curve.
        if step % log_every == 0 or end_of_epoch is not None or step == self.total:
            mean = torch.stack(self.window).mean(0).tolist()
            self.window = []
            self.last = {k: v for k, v in zip(self.keys, mean)}
            if self.bar is not None:
                self.bar.set_postfix({k: f"{v:.3f}" for k, v in self.last.items() if v}, refresh=False)
            if self.live is not None:
                self.live.step = step
                for k, v in self.last.items():
                    self.live.log_metric(f"train/{k}", v)
                self.live.log_metric("train/lr", lr)
                if end_of_epoch is not None:
                    epoch_mean = (self.epoch_sum / self.epoch_n).tolist()
                    for k, v in zip(self.keys, epoch_mean):
                        self.live.log_metric(f"epoch/{k}", v)
                    self.live.log_metric("epoch/epoch", end_of_epoch)
                self.live.next_step()
        if end_of_epoch is not None:
            self.epoch_sum, self.epoch_n = None, 0

    def close(self, step: int) -> None:
        if self.bar is not None:
            self.bar.close()
        if self.live is not None:
            self.live.summary["step"] = step
            self.live.end()


# ----------------------------------------------------------------------------- training

def build_criterion(cfg: dict, num_classes: int) -> SetCriterion:
    m, loss = cfg["matcher"], cfg["loss"]
    matcher = HungarianMatcher(cost_class=m["class"], cost_bbox=m["bbox"], cost_giou=m["giou"])
    return SetCriterion(num_classes, matcher, weights={k: loss[k] for k in LOSS_TERMS},
                        eos_coef=loss["eos_coef"], aux=loss["aux"], gamma_ref=cfg["model"]["gamma_ref"])


def train(config: dict | None, labels, root, checkpoint, live_dir=None, resume: bool = True,
          stop_at: int | None = None, progress: bool = True, init_from=None, meta: dict | None = None) -> dict:
    """Train DETR-DR; returns a summary {step, last window's loss terms, weights_sha256, seconds, ...}.

    config: the learn parameters (missing keys from DEFAULT_CONFIG). labels: the COCO
    labels file of the renders (or its dict); root: the folder its image paths are
    relative to; checkpoint: where the model is written (and resumed from);
    live_dir: the dvclive folder (None: no logging). stop_at: stop after this many
    steps (the schedule still follows ``steps``), to split a run in parts.
    init_from: a checkpoint whose weights start a new run (fine-tuning, e.g. the
    check stage's detection-only or pose-only training); ignored when resuming.
    meta: facts about the renders stored in the checkpoint (JSON values), e.g. the
    watch camera's ``fov_deg`` and the ``render_size``; a checkpoint of other meta is
    not resumed.
    """
    cfg = resolve_config(config)
    checkpoint = Path(checkpoint)
    started = time.time()
    with Context(cfg["device"], cfg["threads"]) as ctx:
        dataset = RenderDataset(labels, root, cfg["model"]["input_size"], cfg["augment"], seed=cfg["seed"])
        num_classes = len(dataset.category_ids)
        if cfg["model"]["num_classes"] != num_classes:
            raise InputError(f"params.yaml: learn.model.num_classes={cfg['model']['num_classes']} but the labels "
                             f"have {num_classes} categories")
        torch.manual_seed(cfg["seed"])
        model = DETRDR.from_config(cfg["model"]).to(ctx.device)
        optimizer = torch.optim.AdamW(model.parameters(), lr=cfg["lr"], weight_decay=cfg["weight_decay"])
        step = 0
        # The renders' camera is part of what the labels mean: another fov is other data.
        fingerprint = data_fingerprint({**dataset.labels, "_meta": dict(meta or {})})
        state = read_checkpoint(checkpoint, map_location=ctx.device) if resume and checkpoint.exists() else None
        reason = resume_mismatch(state, cfg, fingerprint) if state is not None else None
        if reason is not None:
            if ctx.main:
                print(f"learn: {checkpoint} was trained with {reason}; training from scratch", file=sys.stderr)
            state = None
        if state is None and init_from is not None:
            init = read_checkpoint(init_from, map_location=ctx.device)
            if init["model_config"] != model.config or list(init["category_ids"]) != dataset.category_ids:
                raise InputError(f"{init_from}: its model ({init['model_config']}, categories "
                                 f"{init['category_ids']}) does not match learn.model and the labels")
            model.load_state_dict(init["model"])
        if state is not None:
            model.load_state_dict(state["model"])
            optimizer.load_state_dict(state["optimizer"])
            step = int(state["step"])
            torch.set_rng_state(state["rng"]["torch"].cpu())
            random.setstate(_as_python_state(state["rng"]["python"]))
        stop = min(cfg["steps"], stop_at if stop_at is not None else cfg["steps"])
        summary = {"step": step, "checkpoint": str(checkpoint), "resumed_from": step}
        if step >= stop:
            return {**summary, "weights_sha256": weights_fingerprint(model), "seconds": time.time() - started}
        net = model
        if ctx.distributed:
            unused = not all(cfg["loss"][k] for k in LOSS_TERMS)
            net = DistributedDataParallel(model, device_ids=[ctx.device.index] if ctx.device.type == "cuda" else None,
                                          find_unused_parameters=unused)
        criterion = build_criterion(cfg, num_classes).to(ctx.device)
        batches = Batches(dataset, cfg["batch_size"], ctx, cfg["seed"], cfg["num_workers"])
        logger = Logger(ctx, live_dir, resumed=step > 0, start=step, total=stop, progress=progress, cfg=cfg)
        categories = dataset.labels["categories"]
        net.train()
        try:
            for images, targets in batches.from_step(step):
                torch.manual_seed(step_seed(cfg["seed"], step, ctx.rank))
                lr = learning_rate(cfg, step)
                for group in optimizer.param_groups:
                    group["lr"] = lr
                values = train_step(net, criterion, optimizer, images.to(ctx.device),
                                    [_to(t, ctx.device) for t in targets], cfg["grad_clip"], ctx, step + 1, checkpoint)
                step += 1
                epoch_end = step // batches.steps_per_epoch if step % batches.steps_per_epoch == 0 else None
                logger.step(step, values, lr, cfg["log_every"], epoch_end)
                if ctx.main and (step % cfg["checkpoint_every"] == 0 or step == stop):
                    save_checkpoint(checkpoint, model, optimizer, step, cfg, dataset.category_ids, categories,
                                    fingerprint, meta)
                if step >= stop:
                    break
        finally:
            logger.close(step)
        if ctx.distributed:
            dist.barrier()
        return {**summary, "step": step, **logger.last, "weights_sha256": weights_fingerprint(model),
                "seconds": time.time() - started}


def train_step(net, criterion, optimizer, images, targets, grad_clip: float, ctx: Context,
               step: int, checkpoint: Path) -> torch.Tensor:
    """One optimisation step; returns the process-mean loss terms (Logger.KEYS order).

    Raises NonFiniteLossError before the update if a loss term or the gradient is not finite.
    """
    losses = criterion(net(images), targets)
    zero = torch.zeros((), device=images.device)
    values = ctx.all_mean(torch.stack([losses.get(k, zero).detach().float() for k in Logger.KEYS]))
    if not torch.isfinite(values).all():
        bad = ", ".join(f"{k}={v:.4g}" for k, v in zip(Logger.KEYS, values.tolist()) if not math.isfinite(v))
        raise NonFiniteLossError(f"learn: loss is not finite at step {step} ({bad}); training stopped, "
                                 f"the last checkpoint {checkpoint} was kept (try a lower learn.lr)")
    optimizer.zero_grad(set_to_none=True)
    losses["loss"].backward()
    params = [p for p in net.parameters() if p.grad is not None]
    norm = torch.nn.utils.clip_grad_norm_(params, grad_clip if grad_clip > 0 else float("inf"))
    if not torch.isfinite(norm):
        raise NonFiniteLossError(f"learn: gradient is not finite at step {step}; training stopped, "
                                 f"the last checkpoint {checkpoint} was kept (try a lower learn.lr)")
    optimizer.step()
    return values.cpu()


def _to(target: dict, device) -> dict:
    return {k: v.to(device) if isinstance(v, torch.Tensor) else v for k, v in target.items()}


def _as_python_state(state):
    """random.setstate wants tuples; a checkpoint may hold them as lists."""
    if isinstance(state, list):
        return tuple(_as_python_state(s) for s in state)
    return state


# ----------------------------------------------------------------------------- launching

def launch(config: dict | None, labels, root, checkpoint, live_dir=None, resume: bool = True,
           progress: bool = True, meta: dict | None = None) -> dict | None:
    """`train` in this process when ``nproc`` is 1, else under torchrun with nproc processes.

    With several processes the summary is not returned (None); the checkpoint and the
    dvclive folder are the results.
    """
    cfg = resolve_config(config)
    if cfg["nproc"] == 1 or int(os.environ.get("WORLD_SIZE", "1")) > 1:
        return train(cfg, labels, root, checkpoint, live_dir, resume=resume, progress=progress, meta=meta)
    with tempfile.TemporaryDirectory(prefix="drwlc-learn-") as tmp:
        config_path = Path(tmp) / "learn.json"
        config_path.write_text(json.dumps(cfg))
        cmd = [sys.executable, "-m", "torch.distributed.run", "--standalone", "--nproc_per_node",
               str(cfg["nproc"]), "-m", "drwlc.detr.train", "--config", str(config_path),
               "--labels", str(labels), "--root", str(root), "--checkpoint", str(checkpoint)]
        cmd += ["--live-dir", str(live_dir)] if live_dir is not None else []
        cmd += ["--meta", json.dumps(meta)] if meta else []
        cmd += [] if resume else ["--no-resume"]
        cmd += [] if progress else ["--no-progress"]
        rc = subprocess.run(cmd).returncode
    if rc != 0:
        raise InputError(f"learn: training under torchrun with {cfg['nproc']} processes failed "
                         f"(exit code {rc}); see the messages above")
    return None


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
    args = ap.parse_args(argv)
    try:
        config = _read_config(args.config, args.section) if args.config else {}
        meta = _read_meta(args.meta)
        train(config, args.labels, args.root, args.checkpoint, args.live_dir, resume=not args.no_resume,
              stop_at=args.stop_at, progress=not args.no_progress, meta=meta)
    except InputError as e:
        if int(os.environ.get("RANK", "0")) == 0:
            print(f"error: {e}", file=sys.stderr)
        sys.exit(2)


if __name__ == "__main__":
    main()
