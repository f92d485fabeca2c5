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
functions of the seed and the step), resumable exactly from the checkpoint (it records the
pool, which is re-rendered slot for slot with its Rects, and the counters: a resumed run
ends with the weights of an uninterrupted one), stopped by a non-finite loss before
anything is written, and torchrun-capable (each process renders its own views; DDP averages the gradients).
"""

from __future__ import annotations

import hashlib
import math
import os
import shutil
import time
from dataclasses import replace
from pathlib import Path

import cv2
import numpy as np
import torch

from drwlc.check.composite import compose, cut_out, draw_background
from drwlc.check.config import CheckConfig
from drwlc.check.criterion import TERMS, CheckCriterion, CheckTargets
from drwlc.check.views import RenderPool, refresh_steps
from drwlc.composite.backgrounds import load_backgrounds
from drwlc.composite.paste import Cutout
from drwlc.core.config import from_params, to_dict
from drwlc.core.errors import InputError
from drwlc.core.io import list_images, write_json
from drwlc.detr.augment import AugmentConfig, augment
from drwlc.detr.checkpoint import CHECKPOINT_FORMAT, checkpoint_state, load_weights, read_model_checkpoint
from drwlc.detr.config import MatcherConfig
from drwlc.detr.data import xywh_to_normalised_cxcywh
from drwlc.detr.engine import DetrTask
from drwlc.detr.inference import predict
from drwlc.detr.matcher import HungarianMatcher
from drwlc.detr.model import DETRDR
from drwlc.geometry.boxes import mask_to_box
from drwlc.sim.effects import CameraEffects
from drwlc.training import trainer
from drwlc.training.checkpoint import clear_resume, json_fingerprint, weights_fingerprint
from drwlc.training.dist import Context, Execution, to_device
from drwlc.training.log import Logger
from drwlc.training.schedule import Schedule
from drwlc.training.trainer import seed_all

LOG_KEYS = ("loss",) + TERMS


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


def letterboxed(canvas: np.ndarray, visible: list, placed: list, rng: np.random.Generator, min_pixels: int):
    """A composite (S, S, 3) as a photograph of another shape arrives at the network: cropped to a
    random aspect ratio in [1/2, 2] and letterboxed back into the square on white (as
    `drwlc.detr.data.letterbox` does with an image, or a tile at an image's edge); the boxes of what
    stays visible (`visible`: each box's mask), those with at least `min_pixels` kept with their
    `placed` entries."""
    size = canvas.shape[0]
    aspect = float(np.exp(rng.uniform(np.log(0.5), np.log(2.0))))
    w, h = (size, max(1, round(size / aspect))) if aspect >= 1 else (max(1, round(size * aspect)), size)
    x0, y0 = int(rng.integers(0, size - w + 1)), int(rng.integers(0, size - h + 1))
    ox, oy = (size - w) // 2, (size - h) // 2
    out = np.full_like(canvas, 255)
    out[oy:oy + h, ox:ox + w] = canvas[y0:y0 + h, x0:x0 + w]
    boxes, kept = [], []
    for mask, entry in zip(visible, placed):
        seen = mask[y0:y0 + h, x0:x0 + w]
        if seen.sum() >= max(1, min_pixels):
            bx, by, bw, bh = mask_to_box(seen)
            boxes.append([bx + ox, by + oy, bw, bh])
            kept.append(entry)
    return out, boxes, kept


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
        k = int(rng.integers(cc.objects[0], cc.objects[1] + 1))
        if cc.empty and rng.random() < cc.empty:  # a negative: the background alone
            k = 0
        cutouts: list[Cutout] = []
        views: list[np.ndarray] = []
        for i in rng.choice(sources, size=k, replace=len(sources) < k):
            cut = cut_out(to_uint8(pool.rgb[i]), pool.rects[i], cc, alpha=pool.alpha[i])
            if cut is not None:
                cutouts.append(cut)
                views.append(pool.viewpoints[i])
        bg = draw_background(backgrounds, pool.size, rng, cc.background_scale_min)
        placed, visible = [], []
        canvas, boxes = compose(bg, cutouts, rng, cc, placed, visible=visible)
        if cc.aspect and rng.random() < cc.aspect:
            canvas, boxes, placed = letterboxed(canvas, visible, placed, rng, cc.min_pixels)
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


class CheckBatches:
    """The batches of consecutive steps from `start`: renders of the pool (refreshed on the
    steps of `refresh_steps`, each new chunk's Rect predicted by the model) and composites.

    Step k's draws come from a generator seeded by (seed, rank, k), so a resumed run builds
    the same batches.
    """

    def __init__(self, pool: RenderPool, model: DETRDR, backgrounds: list[np.ndarray], cfg: CheckConfig,
                 aug: AugmentConfig, effects: CameraEffects | None, input_size: int, refresh: set[int], start: int,
                 rank: int, device):
        self.pool, self.model, self.backgrounds, self.cfg = pool, model, backgrounds, cfg
        self.aug, self.effects, self.input_size, self.refresh = aug, effects, input_size, refresh
        self.step, self.rank, self.device = start, rank, device

    def __iter__(self):
        cfg, pool = self.cfg, self.pool
        while True:
            step = self.step
            if step in self.refresh:
                predict_rects(self.model, pool, pool.render_chunk())
            rng = np.random.default_rng([cfg.seed, 104729, self.rank, step])
            usable = pool.usable()
            pidx = rng.choice(usable, size=min(cfg.pose_batch, len(usable)), replace=False) if len(usable) else []
            p_img, p_tgt = pose_items(pool, np.asarray(pidx, dtype=int), rng, self.aug, self.input_size)
            c_img, c_tgt = composite_items(pool, self.backgrounds, cfg.composite_batch, rng, cfg, self.input_size,
                                           self.effects)
            # Renders whose object left the image under augmentation carry no pose target.
            keep = [i for i, t in enumerate(p_tgt) if len(t["labels"])]
            p_img, p_tgt = [p_img[i] for i in keep], [p_tgt[i] for i in keep]
            if not p_img and not c_img:
                raise InputError(f"check: no render of step {step + 1} shows the object; widen "
                                 "check.gamma_range or check the NerfTree")
            if step + 1 in self.refresh:
                # The next step refreshes the pool: its renders need no weights, so they are drawn
                # now, with this batch (on the prefetch thread when there is one).
                pool.prerender()
            self.step += 1
            yield torch.stack(p_img + c_img), CheckTargets(len(p_img), [to_device(t, self.device) for t in p_tgt],
                                                           [to_device(t, self.device) for t in c_tgt])


def parameter_groups(model: DETRDR, cfg: CheckConfig) -> list[dict]:
    """AdamW groups: the shared features, the pose head and the detection heads, each at its
    share of the learning rate (one group when the shares are all 1)."""
    if cfg.shared_lr_scale == 1.0 and cfg.pose_lr_scale == 1.0:
        return [{"params": list(model.parameters()), "lr": cfg.lr}]
    pose = [p for n, p in model.named_parameters() if n.startswith("pose_head.")]
    heads = [p for n, p in model.named_parameters() if n.startswith(("class_head.", "box_head."))]
    chosen = {id(p) for p in pose + heads}
    shared = [p for p in model.parameters() if id(p) not in chosen]
    return [{"params": shared, "lr": cfg.lr * cfg.shared_lr_scale}, {"params": pose, "lr": cfg.lr * cfg.pose_lr_scale},
            {"params": heads, "lr": cfg.lr}]


def init_fingerprint(model: DETRDR, tree_path: Path | None, backgrounds: list[np.ndarray] = (),
                     camera: tuple = ()) -> str:
    """What a resumed run must share with the checkpoint: the starting weights, the tree, the
    background photos (as loaded) and the render camera (size, fov, gamma reference)."""
    h = hashlib.sha256(weights_fingerprint(model).encode())
    if tree_path is not None and Path(tree_path).is_file():
        h.update(Path(tree_path).read_bytes())
    for photo in backgrounds:
        h.update(str(photo.shape).encode())
        h.update(np.ascontiguousarray(photo).tobytes())
    if camera:
        h.update(json_fingerprint([float(v) for v in camera]).encode())
    return h.hexdigest()


def learn_config_of(init_state: dict) -> dict:
    """The learn parameters a model was trained with (a check model carries its learn model's)."""
    return init_state.get("learn_config") or init_state.get("config") or {}


class CheckTask(DetrTask):
    """The learn model fine-tuned on `CheckBatches`; its checkpoint records every process's pool."""

    def __init__(self, cfg: CheckConfig, model: DETRDR, net, criterion, optimizer, batches: CheckBatches,
                 ctx: Context, init_state: dict, learn_cfg: dict, fingerprint: str):
        super().__init__(model, net, criterion, optimizer, LOG_KEYS, ctx.device)
        self.cfg, self.loader, self.ctx = cfg, batches, ctx
        self.init_state, self.learn_cfg, self.fingerprint = init_state, learn_cfg, fingerprint

    def batches(self, start: int):
        return iter(self.loader)

    def state(self, done: int) -> dict:
        pool, ctx, init = self.loader.pool, self.ctx, self.init_state
        pools = ctx.all_gather_object(pool.state_dict())  # every process, for its own pool
        # Counts only: timings go to the metrics, so two runs write the same checkpoint.
        return checkpoint_state(
            self.detr, self.optimizer, done, init.get("categories", []), self.detr.category_ids, to_dict(self.cfg),
            self.fingerprint, init.get("meta"), learn_config=self.learn_cfg,
            learn_step=int(init.get("learn_step", init.get("step", 0))),
            check={"rendered_views": pool.rendered * ctx.world}, pools=pools)


def train_check(cfg: CheckConfig, init_checkpoint, renderer, backgrounds: list[np.ndarray], checkpoint,
                render_size: int, fov_deg: float, gamma_ref: float, tree_path=None, live_dir=None,
                resume: bool = True, progress: bool = True, stop_at: int | None = None,
                resume_finished: bool = True) -> dict:
    """Fine-tune the learn model; returns a summary (steps, loss terms, render share, seconds).

    resume_finished: continue (return) a checkpoint that has all `cfg.steps`; the stage passes
    False, so a forced re-run trains again (every process decides alike: nothing is deleted)."""
    checkpoint = Path(checkpoint)
    started = time.perf_counter()
    init_state = read_model_checkpoint(init_checkpoint)
    learn_cfg = learn_config_of(init_state)
    with Context(Execution.of(cfg), "check.device") as ctx:
        seed_all(cfg.seed)
        model = DETRDR.from_config(init_state["model_config"])
        load_weights(model, init_state, init_checkpoint)
        model.category_ids = list(init_state["category_ids"])
        fingerprint = init_fingerprint(model, tree_path, backgrounds, (render_size, fov_deg, gamma_ref))
        model.to(ctx.device)
        groups = parameter_groups(model, cfg)
        optimizer = torch.optim.AdamW(groups, lr=cfg.lr, weight_decay=cfg.weight_decay)
        step = 0
        state = trainer.resume(checkpoint, CHECKPOINT_FORMAT, cfg, fingerprint, "check", ctx,
                               data="another learn model, NerfTree, backgrounds or camera",
                               finished=resume_finished) if resume else None
        if state is not None:
            model.load_state_dict(state["model"])
            optimizer.load_state_dict(state["optimizer"])
            step = int(state["step"])
        stop = min(cfg.steps, stop_at if stop_at is not None else cfg.steps)
        summary = {"step": step, "resumed_from": step}
        if step >= stop:
            return {**summary, **(state or {}).get("check", {}), "weights_sha256": weights_fingerprint(model)}

        input_size = model.config["input_size"]
        aug = from_params(AugmentConfig, learn_cfg.get("augment"), "learn.augment")
        if not cfg.pose_augment:
            aug = replace(aug, enabled=False)
        matcher = HungarianMatcher.from_config(from_params(MatcherConfig, learn_cfg.get("matcher"), "learn.matcher"))
        criterion = CheckCriterion(cfg, model.num_classes, matcher, gamma_ref).to(ctx.device)
        net = ctx.parallel(model, find_unused=True)

        lo, hi = cfg.gamma_range
        pool = RenderPool(renderer, render_size, fov_deg, (lo * gamma_ref, hi * gamma_ref), cfg.pool_size,
                          cfg.render_batch, cfg.seed, ctx.rank)
        refreshes = max(0, math.ceil((cfg.R // ctx.world - cfg.pool_size) / cfg.render_batch))
        when = refresh_steps(cfg.steps, refreshes)
        pools = (state or {}).get("pools") or []
        if len(pools) == ctx.world:
            pool.load_state_dict(pools[ctx.rank])  # exactly the pool the checkpointed run had
        else:
            # Resume from a checkpoint without the pool (an older one): the chunks rendered
            # before `step` are skipped and the pool re-rendered from the last ones (not exact).
            pool.next_chunk = sum(1 for s in when if s < step)
            pool.fill()
            predict_rects(model, pool, slice(0, len(pool)))
        batches = CheckBatches(pool, model, backgrounds, cfg, aug,
                               aug.effects if cfg.composite.camera_effects else None,
                               input_size, when, step, ctx.rank, ctx.device)
        task = CheckTask(cfg, model, net, criterion, optimizer, batches, ctx, init_state, learn_cfg, fingerprint)
        logger = Logger(LOG_KEYS, live_dir, start=step, total=stop, progress=progress, desc="check",
                        log_every=cfg.log_every, main=ctx.main, resumed=step > 0)
        # A refresh step's batch needs the weights the step before it leaves: drawn after that step.
        loop = trainer.Loop("check", Schedule(cfg.steps, cfg.warmup_steps, cfg.lr_min_ratio),
                            tuple(g["lr"] for g in groups), stop, checkpoint, cfg.checkpoint_every,
                            grad_clip=cfg.grad_clip, seed=cfg.seed, ahead=lambda s: s not in when,
                            after=f"training stopped, the last checkpoint {checkpoint} was kept (try a lower check.lr)")
        step = trainer.fit(task, loop, ctx, step, logger)
        seconds = time.perf_counter() - started
        return {**summary, "step": step, **logger.last, "rendered_views": pool.rendered * ctx.world,
                "render_seconds": pool.render_seconds, "seconds": seconds,
                "render_share": pool.render_seconds / max(seconds, 1e-9), "weights_sha256": weights_fingerprint(model)}


def check_inputs(init_checkpoint, backgrounds_dir) -> None:
    if not Path(init_checkpoint).is_file():
        raise InputError(f"{init_checkpoint}: the learn model is missing (run the learn stage)")
    if not Path(backgrounds_dir).is_dir():
        raise InputError(f"{backgrounds_dir}: background folder not found (run the backgrounds stage)")


def run_check(cfg: CheckConfig, model, nerf, watch, backgrounds, out, resume_dir, reports,
              progress: bool = True) -> dict | None:
    """The check stage: fine-tune the learn `model` with the NerfTree in `nerf` and the photos in
    `backgrounds` into `resume_dir`/model.pt, copy it to `out`/model.pt at the end and write
    `reports`/metrics.json (steps, loss terms, rendered views and the render share); returns
    the metrics (None in the processes of a torchrun run other than the first)."""
    from drwlc.nerf import load_renderer
    from drwlc.nerf.artifact import TREE_FILE
    from drwlc.watch.folder import read_watch_meta

    check_inputs(model, backgrounds)
    meta = read_watch_meta(watch, require=("size", "fov_deg", "gamma"), stage="check")
    size = int(cfg.render_size or meta["size"])
    fov = float(cfg.fov_deg or meta["fov_deg"])
    renderer = load_renderer(nerf)
    photos = load_backgrounds(list_images(backgrounds, "background folder"), size, cfg.composite.min_background_px,
                              "check.composite.min_background_px")
    resume = Path(resume_dir) / "model.pt"
    summary = train_check(cfg, model, renderer, photos, resume, size, fov, float(meta["gamma"]),
                          tree_path=Path(nerf) / TREE_FILE, live_dir=Path(reports) / "live", progress=progress,
                          resume_finished=False)
    if int(os.environ.get("RANK", "0")) != 0:
        return None
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    tmp = out / ".model.pt.tmp"
    shutil.copyfile(resume, tmp)
    os.replace(tmp, out / "model.pt")
    keys = ("step",) + LOG_KEYS + ("rendered_views", "render_seconds", "render_share", "seconds")
    metrics = {k: summary[k] for k in keys if k in summary}
    write_json(Path(reports) / "metrics.json", metrics)
    clear_resume(resume_dir)  # the cache serves an interrupted run only (`drwlc.training.checkpoint`)
    return metrics
