"""Checking: fine-tune DETR-DR jointly with the frozen NerfTree and unlabeled backgrounds.

Each step trains on one batch made of two parts, in one forward pass:

* ``pose_batch`` clean renders of random viewpoints from the `RenderPool` (the NerfTree,
  forward only), augmented as in learn; they train the pose branches only
  (`CheckCriterion.pose_losses`);
* ``composite_batch`` composites: the object cut out of pool renders inside the box the
  model predicts (Rect, by morphology AND Rect or by alpha), pasted into crops of the
  background photos; they train the detection branches only (the paper), or, with
  ``composite_pose``, the pose branches too: a pasted object keeps its render's viewpoint.

The renderer is never given to the optimizer and runs under no_grad: the NerfTree stays
as it was (the tests check its tensors). Seeded (viewpoints, composites and dropout are
functions of the seed and the step), resumable from the checkpoint (the pool is
re-rendered on resume), stopped by a non-finite loss before anything is written, and
torchrun-capable (each process renders its own views; DDP averages the gradients).
"""

from __future__ import annotations

import hashlib
import io
import math
import random
import sys
import time
from pathlib import Path

import cv2
import numpy as np
import torch
from torch.nn.parallel import DistributedDataParallel

from drwlc.check.composite import Cutout, background_crop, compose, cut_out
from drwlc.check.config import CheckConfig, resume_mismatch
from drwlc.check.criterion import TERMS, CheckCriterion
from drwlc.check.views import RenderPool, refresh_steps
from drwlc.detr.augment import AugmentConfig, augment
from drwlc.detr.data import xywh_to_normalised_cxcywh
from drwlc.detr.inference import predict
from drwlc.detr.matcher import HungarianMatcher
from drwlc.detr.model import DETRDR
from drwlc.detr.train import (CHECKPOINT_FORMAT, Context, Logger, NonFiniteLossError, read_checkpoint,
                              step_seed, weights_fingerprint)
from drwlc.effects import CameraEffects
from drwlc.errors import InputError
from drwlc.io import atomic_write_bytes, read_rgb


def learning_rate(cfg: CheckConfig, step: int) -> float:
    """Linear warmup, then cosine decay to lr * lr_min_ratio."""
    if step < cfg.warmup_steps:
        return cfg.lr * (step + 1) / cfg.warmup_steps
    t = min(1.0, (step - cfg.warmup_steps) / max(1, cfg.steps - cfg.warmup_steps))
    floor = cfg.lr * cfg.lr_min_ratio
    return floor + (cfg.lr - floor) * 0.5 * (1.0 + math.cos(math.pi * t))


def load_backgrounds(files: list[Path], size: int) -> list[np.ndarray]:
    """Background photos as uint8 RGB, downscaled so their short side is at most 2 x size."""
    out = []
    for f in files:
        img = read_rgb(f)
        short = min(img.shape[:2])
        if short > 2 * size:
            r = 2 * size / short
            img = cv2.resize(img, (max(1, round(img.shape[1] * r)), max(1, round(img.shape[0] * r))),
                             interpolation=cv2.INTER_AREA)
        out.append(img)
    return out


def to_uint8(rgb: np.ndarray) -> np.ndarray:
    return np.clip(np.round(rgb * 255.0), 0, 255).astype(np.uint8)


@torch.no_grad()
def predict_rects(model: DETRDR, pool: RenderPool, sl: slice) -> None:
    """Rect of each render in `sl`: the model's highest-scoring box on it (NaN if none)."""
    images = [to_uint8(x) for x in pool.rgb[sl]]
    results = predict(model, images, score_threshold=0.0, top_k=1, image_ids=list(range(len(images))))
    rects = np.full((len(images), 4), np.nan)
    for r in results:
        rects[r["image_id"]] = r["bbox"]
    pool.rects[sl] = rects


def resize_square(rgb: np.ndarray, size: int) -> tuple[np.ndarray, float]:
    """uint8 square image -> float (size, size, 3) in [0, 1] and the scale applied."""
    r = size / rgb.shape[0]
    if rgb.shape[0] != size:
        rgb = cv2.resize(rgb, (size, size), interpolation=cv2.INTER_AREA if r < 1 else cv2.INTER_LINEAR)
    return rgb.astype(np.float32) / 255.0, r


def pose_items(pool: RenderPool, idx: np.ndarray, rng: np.random.Generator, aug: AugmentConfig,
               input_size: int) -> tuple[list[torch.Tensor], list[dict]]:
    """Augmented clean renders and their targets (one object each: alpha box and drawn pose)."""
    images, targets = [], []
    for i in idx:
        img, _, boxes, poses, keep = augment(pool.rgb[i], pool.alpha[i], pool.boxes[i][None], pool.viewpoints[i][None],
                                             rng, aug, out_size=input_size)
        images.append(torch.from_numpy(np.ascontiguousarray(img.transpose(2, 0, 1))).float())
        targets.append({"labels": torch.zeros(len(keep), dtype=torch.int64),
                        "boxes": xywh_to_normalised_cxcywh(boxes, input_size),
                        "pose": torch.as_tensor(poses, dtype=torch.float32).reshape(-1, 3)})
    return images, targets


def composite_items(pool: RenderPool, backgrounds: list[np.ndarray], n: int, rng: np.random.Generator,
                    cfg: CheckConfig, input_size: int, effects: CameraEffects | None = None
                    ) -> tuple[list[torch.Tensor], list[dict]]:
    """`n` composites of pool cut-outs in background crops and their box targets; `effects`
    (a camera's look, as learn's augmentation puts on the renders) go on each composite.

    The pose target of a pasted object is its render's viewpoint with gamma divided by the
    paste scale (a zoom by s looks like a camera s times closer, as in learn's augmentation);
    it is used only with ``cfg.composite_pose``.
    """
    sources = pool.with_rect()
    images, targets = [], []
    if len(sources) == 0:
        return images, targets
    cc = cfg.composite
    for _ in range(n):
        k = int(rng.integers(cc.objects_min, cc.objects_max + 1))
        cutouts: list[Cutout] = []
        views: list[np.ndarray] = []
        for i in rng.choice(sources, size=k, replace=len(sources) < k):
            cut = cut_out(to_uint8(pool.rgb[i]), pool.rects[i], cc, alpha=pool.alpha[i])
            if cut is not None:
                cutouts.append(cut)
                views.append(pool.viewpoints[i])
        bg = background_crop(backgrounds[int(rng.integers(len(backgrounds)))], pool.size, rng, cc.background_scale_min)
        placed: list = []
        canvas, boxes = compose(bg, cutouts, rng, cc, placed)
        pose = np.array([[views[j][0], views[j][1], views[j][2] / s] for j, s in placed]).reshape(-1, 3)
        img, r = resize_square(canvas, input_size)
        if effects is not None and effects.active:
            img = np.clip(effects.apply_float(img, rng), 0.0, 1.0)
        b = np.asarray(boxes, dtype=np.float64).reshape(-1, 4) * r
        images.append(torch.from_numpy(np.ascontiguousarray(img.transpose(2, 0, 1))).float())
        targets.append({"labels": torch.zeros(len(b), dtype=torch.int64),
                        "boxes": xywh_to_normalised_cxcywh(b, input_size),
                        "pose": torch.as_tensor(pose, dtype=torch.float32)})
    return images, targets


def init_fingerprint(model: DETRDR, tree_path: Path | None) -> str:
    """What a resumed run must share with the checkpoint: the starting weights and the tree."""
    h = hashlib.sha256(weights_fingerprint(model).encode())
    if tree_path is not None and Path(tree_path).is_file():
        h.update(Path(tree_path).read_bytes())
    return h.hexdigest()


def save_checkpoint(path: Path, init_state: dict, model: DETRDR, optimizer, step: int, cfg: CheckConfig,
                    fingerprint: str, extra: dict) -> None:
    """Same format as learn's checkpoints (so `load_model` reads it), plus the check state."""
    state = {k: v for k, v in init_state.items() if k not in ("model", "optimizer")}
    state.update({"format": CHECKPOINT_FORMAT, "model": model.state_dict(), "optimizer": optimizer.state_dict(),
                  "step": step, "rng": {"torch": torch.get_rng_state(), "python": random.getstate()},
                  "check_config": cfg.to_dict(), "check_fingerprint": fingerprint,
                  "learn_step": int(init_state.get("learn_step", init_state.get("step", 0))), "check": extra})
    buf = io.BytesIO()
    torch.save(state, buf)
    atomic_write_bytes(path, buf.getvalue())


def train_check(cfg: CheckConfig, init_checkpoint, renderer, backgrounds: list[np.ndarray], checkpoint,
                render_size: int, fov_deg: float, gamma_ref: float, tree_path=None, live_dir=None,
                resume: bool = True, progress: bool = True, stop_at: int | None = None) -> dict:
    """Fine-tune the learn model; returns a summary (steps, loss terms, render share, seconds)."""
    checkpoint = Path(checkpoint)
    started = time.perf_counter()
    init_state = read_checkpoint(init_checkpoint)
    with Context(cfg.device, cfg.threads) as ctx:
        torch.manual_seed(cfg.seed)
        model = DETRDR.from_config(init_state["model_config"])
        model.load_state_dict(init_state["model"])
        model.category_ids = list(init_state["category_ids"])
        fingerprint = init_fingerprint(model, tree_path)
        model.to(ctx.device)
        optimizer = torch.optim.AdamW(model.parameters(), lr=cfg.lr, weight_decay=cfg.weight_decay)
        step, state = 0, None
        if resume and checkpoint.is_file():
            state = read_checkpoint(checkpoint, map_location=ctx.device)
            reason = resume_mismatch(state.get("check_config") or {}, cfg.to_dict())
            if reason is None and state.get("check_fingerprint") != fingerprint:
                reason = "another learn model or NerfTree"
            if reason is None and int(state["step"]) > cfg.steps:  # a longer run is not this run's result
                reason = f"{int(state['step'])} steps (now check.steps={cfg.steps})"
            if reason is not None:
                if ctx.main:
                    print(f"check: {checkpoint} was trained with {reason}; starting again", file=sys.stderr)
                state = None
        if state is not None:
            model.load_state_dict(state["model"])
            optimizer.load_state_dict(state["optimizer"])
            step = int(state["step"])
        stop = min(cfg.steps, stop_at if stop_at is not None else cfg.steps)
        summary = {"step": step, "resumed_from": step}
        if step >= stop:
            return {**summary, **(state or {}).get("check", {}), "weights_sha256": weights_fingerprint(model)}

        input_size = model.config["input_size"]
        learn_aug = (init_state.get("config") or {}).get("augment") or {}
        aug = AugmentConfig.from_dict(learn_aug, "learn.augment") if learn_aug else AugmentConfig()
        if not cfg.pose_augment:
            aug = AugmentConfig(**{**aug.__dict__, "enabled": False})
        composite_effects = aug.camera_effects() if cfg.composite.camera_effects else None
        matcher = HungarianMatcher(*_matcher_costs(init_state))
        criterion = CheckCriterion(cfg, model.num_classes, matcher, gamma_ref).to(ctx.device)
        net = model
        if ctx.distributed:
            net = DistributedDataParallel(model, find_unused_parameters=True,
                                          device_ids=[ctx.device.index] if ctx.device.type == "cuda" else None)

        pool = RenderPool(renderer, render_size, fov_deg, (cfg.gamma_min * gamma_ref, cfg.gamma_max * gamma_ref),
                          cfg.pool_size, cfg.render_batch, cfg.seed, ctx.rank)
        refreshes = max(0, math.ceil((cfg.R // ctx.world - cfg.pool_size) / cfg.render_batch))
        when = refresh_steps(cfg.steps, refreshes)
        # Resume: the chunks rendered before `step` are skipped, the pool re-rendered from the last ones.
        done = sum(1 for s in when if s < step)
        pool.next_chunk = done  # the pool then held chunks done .. done + fill chunks - 1
        pool.fill()
        predict_rects(model, pool, slice(0, len(pool)))

        logger = Logger(ctx, live_dir, resumed=step > 0, start=step, total=stop, progress=progress,
                        keys=("loss",) + TERMS, desc="check")
        last = {}
        net.train()
        try:
            while step < stop:
                if step in when:
                    sl = pool.render_chunk()
                    predict_rects(model, pool, sl)
                rng = np.random.default_rng([cfg.seed, 104729, ctx.rank, step])
                torch.manual_seed(step_seed(cfg.seed, step, ctx.rank))
                usable = pool.usable()
                pidx = rng.choice(usable, size=min(cfg.pose_batch, len(usable)), replace=False) if len(usable) else []
                p_img, p_tgt = pose_items(pool, np.asarray(pidx, dtype=int), rng, aug, input_size)
                c_img, c_tgt = composite_items(pool, backgrounds, cfg.composite_batch, rng, cfg, input_size,
                                               composite_effects)
                # Renders whose object left the image under augmentation carry no pose target.
                keep = [i for i, t in enumerate(p_tgt) if len(t["labels"])]
                p_img, p_tgt = [p_img[i] for i in keep], [p_tgt[i] for i in keep]
                lr = learning_rate(cfg, step)
                for g in optimizer.param_groups:
                    g["lr"] = lr
                if not p_img and not c_img:
                    raise InputError(f"check: no render of step {step + 1} shows the object; widen "
                                     "check.gamma_min / gamma_max or check the NerfTree")
                images = torch.stack(p_img + c_img).to(ctx.device)
                losses = criterion(net(images), len(p_img), [_to(t, ctx.device) for t in p_tgt],
                                   [_to(t, ctx.device) for t in c_tgt])
                values = torch.stack([losses["loss"].detach()] +
                                     [losses[k].detach() if k in losses else torch.zeros(()) for k in TERMS])
                values = ctx.all_mean(values.float().cpu())
                if not torch.isfinite(values).all():
                    raise NonFiniteLossError(f"check: loss is not finite at step {step + 1}; training stopped, "
                                             f"the last checkpoint {checkpoint} was kept (try a lower check.lr)")
                optimizer.zero_grad(set_to_none=True)
                losses["loss"].backward()
                params = [p for p in net.parameters() if p.grad is not None]
                norm = torch.nn.utils.clip_grad_norm_(params, cfg.grad_clip if cfg.grad_clip > 0 else float("inf"))
                if not torch.isfinite(norm):
                    raise NonFiniteLossError(f"check: gradient is not finite at step {step + 1}; training stopped, "
                                             f"the last checkpoint {checkpoint} was kept (try a lower check.lr)")
                optimizer.step()
                step += 1
                logger.step(step, values, lr, cfg.log_every)
                last = logger.last
                if ctx.main and (step % cfg.checkpoint_every == 0 or step == stop):
                    seconds = time.perf_counter() - started
                    save_checkpoint(checkpoint, init_state, model, optimizer, step, cfg, fingerprint,
                                    {"rendered_views": pool.rendered * ctx.world,
                                     "render_seconds": pool.render_seconds, "seconds": seconds})
        finally:
            logger.close(step)
        seconds = time.perf_counter() - started
        return {**summary, "step": step, **last, "rendered_views": pool.rendered * ctx.world,
                "render_seconds": pool.render_seconds, "render_share": pool.render_seconds / max(seconds, 1e-9),
                "seconds": seconds, "weights_sha256": weights_fingerprint(model)}


def _matcher_costs(init_state: dict) -> tuple[float, float, float]:
    m = (init_state.get("config") or {}).get("matcher") or {}
    return float(m.get("class", 1.0)), float(m.get("bbox", 5.0)), float(m.get("giou", 2.0))


def _to(target: dict, device) -> dict:
    return {k: v.to(device) if isinstance(v, torch.Tensor) else v for k, v in target.items()}


def check_inputs(init_checkpoint, backgrounds_dir) -> None:
    if not Path(init_checkpoint).is_file():
        raise InputError(f"{init_checkpoint}: the learn model is missing (run the learn stage)")
    if not Path(backgrounds_dir).is_dir():
        raise InputError(f"{backgrounds_dir}: background folder not found (run the backgrounds stage)")
