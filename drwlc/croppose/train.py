"""The crop_pose stage: CoordNet trained on NerfTree crops (`drwlc.croppose.views`), measured on
held-out synthetic crops by PnP, saved with its coordinate normalisation.

It needs the NerfTree and the training backgrounds, not the detector: it trains on boxes jittered
as a detector's err, so retraining learn or check leaves it cached.
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np
import torch

from drwlc.composite.backgrounds import load_backgrounds
from drwlc.core.io import list_images, write_json
from drwlc.core.machine import STAGE_THREADS
from drwlc.core.seeds import rng_for
from drwlc.croppose.augment import composite
from drwlc.croppose.config import CropPoseConfig
from drwlc.croppose.loss import canonical_points, coord_loss, grid_targets, symmetry_turns
from drwlc.croppose.model import CoordNet
from drwlc.croppose.pnp import CropPoseEstimator, save_model, solve_pnp
from drwlc.croppose.views import CropWindow, PoseDistribution, render_crops
from drwlc.geometry.symmetry import CONTINUOUS, symmetric_rotation_error_deg
from drwlc.training import trainer
from drwlc.training.dist import Context, Execution
from drwlc.training.log import Curve
from drwlc.training.schedule import Schedule

KEYS = ("loss", "mask", "coords")


def object_extent(renderer) -> tuple[np.ndarray, np.ndarray, float]:
    """(centre (3,), half extent (3,), bounding radius) of the NerfTree's occupied cells."""
    occ = renderer.occupancy
    cells = occ.centres().reshape(-1, 3)[occ.mask.reshape(-1)].numpy().astype(np.float64)
    half_voxel = occ.voxel.numpy() / 2
    if len(cells):
        lo, hi = cells.min(0) - half_voxel, cells.max(0) + half_voxel
    else:  # nothing occupied: the grid's box
        lo, hi = occ.aabb.numpy().astype(np.float64)
    return (lo + hi) / 2, (hi - lo) / 2, float(np.linalg.norm((hi - lo) / 2))


def render_set(renderer, cfg: CropPoseConfig, dist: PoseDistribution, n: int, radius: float,
               rng: np.random.Generator, desc: str, progress: bool):
    """n rendered crops in batches of `render_batch`, concatenated (`drwlc.croppose.views.CropBatch` fields)."""
    from tqdm import tqdm

    parts = []
    with tqdm(total=n, desc=desc, unit="crop", disable=not progress, mininterval=1.0) as bar:
        while sum(len(p.r) for p in parts) < n:
            k = min(cfg.render_batch, n - sum(len(p.r) for p in parts))
            parts.append(render_crops(renderer, dist, rng, k, cfg.size, cfg.margin, radius))
            bar.update(k)
    out = {key: np.concatenate([getattr(p, key) for p in parts]) for key in ("rgb", "alpha", "points", "r", "t")}
    out["cameras"] = [c for p in parts for c in p.cameras]
    return out


def normalised_points(crops: dict, centre, scale, symmetry) -> np.ndarray:
    points = crops["points"].astype(np.float64)
    if symmetry == CONTINUOUS:
        points = canonical_points(points, crops["r"], crops["t"])
    hit = crops["alpha"][..., None] > 1e-4
    return np.where(hit, (points - centre) / scale, 0.0).astype(np.float32)


def batch(crops: dict, points: np.ndarray, index, photos, rng, cfg: CropPoseConfig):
    """Inputs (B, 3, S, S) in [0, 1], visible shares (B, G, G) and normalised targets (B, G, G, 3)."""
    inputs, visible = zip(*(composite(crops["rgb"][i], crops["alpha"][i], photos, rng, cfg) for i in index))
    share, target = grid_targets(np.stack(visible), points[index])
    x = torch.from_numpy(np.stack(inputs)).permute(0, 3, 1, 2).float() / 255.0
    return x, torch.from_numpy(share), torch.from_numpy(target)


class CropTask:
    """CoordNet on fresh composites of the rendered crops each step (their own seeded stream)."""

    keys = KEYS

    def __init__(self, model: CoordNet, crops: dict, points: np.ndarray, photos, turns, cfg: CropPoseConfig):
        self.model, self.crops, self.points, self.cfg = model, crops, points, cfg
        self.photos, self.turns = photos, turns
        self.optimizer = torch.optim.AdamW(model.parameters(), lr=cfg.lr, weight_decay=cfg.weight_decay)
        self.params = list(model.parameters())

    def batches(self, start: int):
        rng, cfg, n = rng_for(self.cfg.seed, 2), self.cfg, len(self.points)
        while True:
            yield batch(self.crops, self.points, rng.integers(0, n, cfg.batch_size), self.photos, rng, cfg)

    def losses(self, step: int, batch) -> dict:
        x, share, target = batch
        logits, coords = self.model(x)
        loss, terms = coord_loss(logits, coords, share, target, self.turns, self.cfg.w_mask, self.cfg.w_coords)
        return {"loss": loss, **{k: torch.tensor(v) for k, v in terms.items()}}


def train(model: CoordNet, crops: dict, points: np.ndarray, photos, turns, cfg: CropPoseConfig,
          progress: bool) -> list[dict]:
    """AdamW on fresh composites of the rendered crops each step; the loss curve (window means)."""
    task = CropTask(model, crops, points, photos, turns, cfg)
    curve = Curve(KEYS, cfg.steps, cfg.log_every, progress, "crop_pose")
    with Context(Execution.of(cfg), "crop_pose") as ctx:
        trainer.fit(task, trainer.Loop("crop_pose", Schedule(cfg.steps, cfg.warmup_steps, cfg.lr_min_ratio),
                                       (cfg.lr,), cfg.steps), ctx, 0, curve)
    return curve.rows


def heldout_metrics(estimator: CropPoseEstimator, crops: dict, photos, symmetry, cfg: CropPoseConfig) -> dict:
    """PnP on held-out crops composited like training's (their own seed): rotation error (modulo
    the symmetry), the share found, and the time a crop pose takes on one thread."""
    rng = rng_for(cfg.seed, 3)
    errors, seconds = [], []
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        for i in range(len(crops["r"])):
            image, _ = composite(crops["rgb"][i], crops["alpha"][i], photos, rng, cfg)
            start = time.perf_counter()
            prob, pts = estimator.predict(image[None])
            found = solve_pnp(prob[0], pts[0], CropWindow(0.0, 0.0, float(cfg.size)), cfg.size,
                              crops["cameras"][i], cfg)
            seconds.append(time.perf_counter() - start)
            errors.append(np.nan if found is None else
                          float(symmetric_rotation_error_deg(found.r, crops["r"][i], symmetry)))
    finally:
        torch.set_num_threads(threads)
    e = np.asarray(errors)
    ok = e[np.isfinite(e)]
    return {"heldout_crops": int(len(e)), "found_share": float(len(ok) / max(len(e), 1)),
            "rot_err_median_deg": float(np.median(ok)) if len(ok) else None,
            "rot_err_mean_deg": float(np.mean(ok)) if len(ok) else None,
            "within_5deg": float(np.mean(np.nan_to_num(e, nan=1e9) <= 5.0)) if len(e) else None,
            "within_15deg": float(np.mean(np.nan_to_num(e, nan=1e9) <= 15.0)) if len(e) else None,
            "ms_per_crop": 1000.0 * float(np.median(seconds)) if seconds else None}


def run_crop_pose(cfg: CropPoseConfig, nerf, watch, backgrounds, out, reports, symmetry=None,
                  progress: bool = True) -> dict:
    """Train CoordNet and write `out`/model.pt and `reports`/crop_pose/ (metrics.json, the loss
    curve, a figure of held-out predictions); returns the metrics."""
    from drwlc.nerf import load_renderer
    from drwlc.training.log import write_curve
    from drwlc.watch.folder import read_watch_meta

    trainer.seed_all(cfg.seed)
    torch.set_num_threads(STAGE_THREADS)
    meta = read_watch_meta(watch, require=("gamma",), stage="crop_pose")
    renderer = load_renderer(nerf)
    photos = load_backgrounds(list_images(backgrounds, "backgrounds folder"), cfg.size)
    centre, scale, radius = object_extent(renderer)
    rig = float(meta["gamma"])
    dist = PoseDistribution((cfg.gamma_range[0] * rig, cfg.gamma_range[1] * rig), cfg.roll_deg,
                            tuple(cfg.fov_range), box_shift=cfg.box_shift, box_scale=cfg.box_scale)
    started = time.perf_counter()
    crops = render_set(renderer, cfg, dist, cfg.views, radius, rng_for(cfg.seed, 0), "crop_pose renders", progress)
    held = render_set(renderer, cfg, dist, cfg.heldout, radius, rng_for(cfg.seed, 1), "crop_pose held-out",
                      progress) if cfg.heldout else None
    render_seconds = time.perf_counter() - started
    model = CoordNet(cfg.channels)
    history = train(model, crops, normalised_points(crops, centre, scale, symmetry), photos, symmetry_turns(symmetry),
                    cfg, progress)
    estimator = CropPoseEstimator(model, centre, scale, cfg)
    metrics = {"render_seconds": render_seconds, "train_seconds": time.perf_counter() - started - render_seconds,
               "final_loss": history[-1]["loss"], "final_coords_l1": history[-1]["coords"]}
    if held is not None:
        metrics.update(heldout_metrics(estimator, held, photos, symmetry, cfg))
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    save_model(out / "model.pt", model, centre, scale, cfg, symmetry)
    report = Path(reports) / "crop_pose"
    report.mkdir(parents=True, exist_ok=True)
    write_json(report / "metrics.json", metrics)
    write_curve(history, report / "train")
    if held is not None:
        from drwlc.croppose.figure import predictions_figure

        predictions_figure(estimator, held, photos, cfg, report / "predictions.png")
    return metrics
