"""Fitting the field to a capture, then baking the NerfTree.

`fit` trains a `GridField` on the capture's rays with valid + pivotal sampling against the
white backdrop: the backdrop is the renderer's background colour, so the field learns the
object only. Per-image colour gains (normalised to a geometric mean of 1 over the capture)
absorb each camera's exposure and white balance. `FitTask` is what the one training loop
(`drwlc.training.trainer`) runs: it writes a checkpoint atomically every `checkpoint_every`
steps, continued under the one resume policy (`drwlc.training.checkpoint`).
"""

from __future__ import annotations

import hashlib
import itertools
import math
import time
from dataclasses import dataclass
from dataclasses import field as dc_field
from pathlib import Path

import torch
import torch.nn.functional as F
from tqdm import tqdm

from drwlc.core.config import to_dict
from drwlc.core.errors import InputError
from drwlc.geometry.viewpoint import REFERENCE_RADIUS
from drwlc.nerf.config import NerfFitConfig
from drwlc.nerf.data import Capture, carve, estimate_aabb, foreground_masks
from drwlc.nerf.field import INIT_DENSITY, GridField
from drwlc.nerf.occupancy import OccupancyGrid
from drwlc.nerf.rays import camera_rays
from drwlc.nerf.render import Renderer, SamplingConfig
from drwlc.nerf.sampling import packed_weights, ray_bounds, valid_samples
from drwlc.nerf.tree import NerfTree
from drwlc.training import trainer
from drwlc.training.dist import Context, Execution
from drwlc.training.schedule import Schedule
from drwlc.training.trainer import seed_all

CHECKPOINT = "checkpoint.pt"
CHECKPOINT_FORMAT = "drwlc-nerf-fit/1"


@dataclass
class FitResult:
    field: GridField
    occupancy: OccupancyGrid
    sampling: SamplingConfig
    log_gain: torch.Tensor
    steps: int
    train_seconds: float
    history: list = dc_field(default_factory=list)
    resumed_from: int = 0

    def renderer(self) -> Renderer:
        return Renderer(self.field, self.occupancy, self.sampling)


def select_device(name: str) -> torch.device:
    if name == "auto":
        return torch.device("cuda" if torch.cuda.is_available() else "cpu")
    if name.startswith("cuda") and not torch.cuda.is_available():
        raise InputError(f"params.yaml: nerf_fit.device={name!r} but CUDA is not available")
    return torch.device(name)


def psnr_from_mse(mse: float) -> float:
    return -10.0 * math.log10(max(mse, 1e-12))


def scene_scale(capture: Capture) -> float:
    """Rig radius / `REFERENCE_RADIUS`: the factor from the scene-unit knobs (near, aabb_margin,
    the initial density's unit) to this capture's units. Densities are per unit length, so a
    small object's coarse steps are short and the reference rig's initial density would leave
    them below the occupancy threshold: the grid empties and the fit collapses. With the knobs
    scaled, an object of any size trains as the same object at the reference size would."""
    return capture.radius / REFERENCE_RADIUS


def scene_box(capture: Capture, cfg: NerfFitConfig, masks: torch.Tensor | None) -> torch.Tensor:
    if cfg.aabb != "auto":
        return torch.tensor(cfg.aabb, dtype=torch.float32)
    return estimate_aabb(capture, masks, cfg.aabb_margin * scene_scale(capture),
                         min_background_views=cfg.hull_min_background_views)


def make_occupancy(capture: Capture, cfg: NerfFitConfig, aabb: torch.Tensor, masks) -> OccupancyGrid:
    occ = OccupancyGrid(aabb, cfg.coarse_res)
    if cfg.hull:
        prior = carve(occ.centres(), masks, capture.c2w, capture.intrinsics, cfg.hull_min_background_views)
        prior = prior.reshape(occ.res)
        prior = F.max_pool3d(prior[None, None].float(), 3, 1, 1)[0, 0] > 0  # one voxel of slack
        occ.prior = prior
    return occ


def fingerprint(capture: Capture) -> str:
    """What a resumed fit must share with its checkpoint besides the parameters: the capture."""
    h = hashlib.sha256(capture.images.numpy().tobytes())
    h.update(capture.c2w.numpy().tobytes())
    return h.hexdigest()


class FitLog:
    """nerf_fit's curve: rows {step (0-based), loss, psnr of the loss's running mean} every
    `log_every` steps from step 0 and at the last, and the progress bar."""

    def __init__(self, cfg: NerfFitConfig, start: int, resumed: dict, status, progress: bool):
        self.log_every, self.total, self.status = cfg.log_every, cfg.steps, status
        # A resumed run continues the curve and the running mean, so the curve and meta match too.
        self.history, self.ema_mse = resumed.get("history", []), resumed.get("ema_mse")
        self.bar = tqdm(total=cfg.steps, initial=start, desc="nerf_fit", unit="step", disable=not progress,
                        mininterval=1.0)

    def step(self, done: int, values: torch.Tensor, lr: float) -> None:
        m = float(values[0])
        self.ema_mse = m if self.ema_mse is None else 0.9 * self.ema_mse + 0.1 * m
        self.bar.update(1)
        if (done - 1) % self.log_every == 0 or done == self.total:
            p = psnr_from_mse(self.ema_mse)
            self.bar.set_postfix(loss=f"{m:.5f}", psnr=f"{p:.2f}", **self.status())
            self.history.append({"step": done - 1, "loss": m, "psnr": p})

    def close(self, step: int) -> None:
        self.bar.close()


class FitTask:
    """The field (and the per-image gains) on rays drawn from the capture's candidates each step,
    the occupancy grid (and the rays' bounds) following the field."""

    keys = ("loss",)

    def __init__(self, cfg: NerfFitConfig, capture: Capture, field: GridField, renderer: Renderer, log_gain,
                 optimizer, gen: torch.Generator, d_img: torch.Tensor, cand: torch.Tensor, step_len: float, fp: str):
        self.cfg, self.capture, self.model, self.renderer, self.log_gain = cfg, capture, field, renderer, log_gain
        self.optimizer, self.gen, self.cand, self.step_len, self.fp = optimizer, gen, cand, step_len, fp
        self.params = [p for g in optimizer.param_groups for p in g["params"]]
        self.rays_per_image = capture.images.shape[1] * capture.images.shape[2]
        self.origins, self.dirs = capture.c2w[:, :3, 3], d_img.reshape(-1, 3)
        self.pixels = capture.images.reshape(-1, 3)
        self.bounds, self.n_fine, self.log, self.t_start = None, 0, None, time.perf_counter()

    @property
    def occupancy(self) -> OccupancyGrid:
        return self.renderer.occupancy

    def load(self, ck: dict) -> None:
        self.model.load_state_dict(ck["field"])
        self.optimizer.load_state_dict(ck["optimizer"])
        with torch.no_grad():
            self.log_gain.copy_(ck["log_gain"])
        self.renderer.occupancy = OccupancyGrid.from_state(ck["occupancy"])
        self.gen.set_state(ck["generator"])
        self.t_start = time.perf_counter() - ck["elapsed"]
        # A resumed run restores the bounds it was using, so it continues exactly as the
        # uninterrupted run would.
        self.bounds = ck.get("bounds")

    def batches(self, start: int):
        return itertools.count(start)  # a step's rays come from the generator after its occupancy update

    def losses(self, step: int, batch) -> dict:
        cfg, occ, capture = self.cfg, self.occupancy, self.capture
        if step % cfg.occupancy_interval == 0:
            occ.update(self.model, cfg.occupancy_momentum, cfg.occupancy_threshold, self.step_len, generator=self.gen)
        # Bounds follow the occupancy every `bounds_every` updates.
        if self.bounds is None or step % (cfg.occupancy_interval * cfg.bounds_every) == 0:
            near = self.renderer.sampling.near
            self.bounds = [b.reshape(-1) for b in ray_bounds(occ, capture.c2w, capture.intrinsics, near)]
        sel = self.cand[torch.randint(0, self.cand.numel(), (cfg.batch_rays,), generator=self.gen)]
        img = sel // self.rays_per_image
        out = self.renderer.render_rays(self.origins[img], self.dirs[sel], t_lo=self.bounds[0][sel],
                                        t_hi=self.bounds[1][sel], train=True, generator=self.gen)
        self.n_fine = out["n_fine"]
        pred = out["rgb"]
        if cfg.appearance:
            gain = torch.exp(self.log_gain - self.log_gain.mean(0, keepdim=True))
            pred = (pred * gain[img]).clamp(max=1.0)
        return {"loss": F.mse_loss(pred, self.pixels[sel])}

    def status(self) -> dict:
        return {"occ": f"{self.occupancy.occupied_fraction:.3f}", "fine": self.n_fine}

    def state(self, done: int) -> dict:
        return {"format": CHECKPOINT_FORMAT, "config": to_dict(self.cfg), "fingerprint": self.fp, "step": done,
                "field": self.model.state_dict(), "optimizer": self.optimizer.state_dict(),
                "log_gain": self.log_gain.detach(), "occupancy": self.occupancy.state_dict(),
                "generator": self.gen.get_state(), "history": self.log.history,
                "elapsed": time.perf_counter() - self.t_start, "bounds": self.bounds, "ema_mse": self.log.ema_mse}


def fit(capture: Capture, cfg: NerfFitConfig, resume_dir: Path | None = None, progress: bool = True) -> FitResult:
    """Train the network field on `capture`; resumable from `resume_dir`/checkpoint.pt.

    The curve is kept in `FitResult.history` (and in the checkpoint, so a resumed run has all
    of it); `drwlc.training.log.write_curve` logs it with dvclive afterwards. dvclive is not used during the fit
    because importing it (it imports dvc) slowed the training loop several-fold on 2 cores.
    """
    with Context(Execution.of(cfg), "nerf_fit.device") as ctx:
        seed_all(cfg.seed)
        gen = torch.Generator().manual_seed(cfg.seed)
        need_masks = cfg.hull or cfg.aabb == "auto"
        masks = foreground_masks(capture.images, cfg.hull_threshold, cfg.hull_dilate_px) if need_masks else None
        scale = scene_scale(capture)
        aabb = scene_box(capture, cfg, masks)
        occ = make_occupancy(capture, cfg, aabb, masks)
        step_len = float(cfg.coarse_step * occ.voxel.min())
        sampling = SamplingConfig(step=step_len, pivot_threshold=cfg.pivot_threshold, per_pivot=cfg.fine_per_pivot,
                                  dilate=cfg.pivot_dilate, max_pivots=cfg.max_pivots, near=cfg.near * scale)
        field = GridField(aabb, cfg.grid_levels, cfg.grid_features, cfg.hidden, init_density=INIT_DENSITY / scale)
        # Start every prior voxel just occupied, so momentum empties unsupported voxels quickly.
        occ.density = occ.prior.float() * (-1.01 * math.log(1.0 - cfg.occupancy_threshold) / step_len)
        occ.set_threshold(cfg.occupancy_threshold, step_len)
        renderer = Renderer(field, occ, sampling, background=(1.0, 1.0, 1.0))

        n = capture.images.shape[0]
        _, d_img, _ = camera_rays(capture.c2w, capture.intrinsics)
        cand = candidate_rays(occ, capture.c2w[:, :3, 3], d_img, step_len, sampling.near)
        if cand.numel() == 0:
            raise InputError(f"{capture.root}: no camera ray meets the scene box {aabb.tolist()} "
                             "(check poses / nerf_fit.aabb)")

        log_gain = torch.zeros(n, 3, requires_grad=True)
        groups = [{"params": field.grid_parameters(), "lr": cfg.lr_grid, "eps": 1e-15},
                  {"params": field.mlp_parameters(), "lr": cfg.lr_mlp}]
        if cfg.appearance:
            groups.append({"params": [log_gain], "lr": 1e-3})
        opt = torch.optim.Adam(groups, betas=(0.9, 0.99))
        base_lrs = tuple(g["lr"] for g in opt.param_groups)

        task = FitTask(cfg, capture, field, renderer, log_gain, opt, gen, d_img, cand, step_len, fingerprint(capture))
        ckpt_path = Path(resume_dir) / CHECKPOINT if resume_dir else None
        ck = trainer.resume(ckpt_path, CHECKPOINT_FORMAT, cfg, task.fp, "nerf_fit", ctx, data="another capture")
        if ck is not None:
            task.load(ck)
        start = ck["step"] if ck is not None else 0
        task.log = FitLog(cfg, start, ck or {}, task.status, progress)
        loop = trainer.Loop("nerf_fit", Schedule(cfg.steps, min_ratio=cfg.lr_min_ratio, shape="exponential"),
                            base_lrs, cfg.steps, ckpt_path, cfg.checkpoint_every, save_last=False,
                            after="nothing was written (lower nerf_fit.lr_grid / lr_mlp or check the capture images)")
        trainer.fit(task, loop, ctx, start, task.log)
    return FitResult(field=field, occupancy=task.occupancy, sampling=sampling, log_gain=log_gain.detach(),
                     steps=cfg.steps, train_seconds=time.perf_counter() - task.t_start, history=task.log.history,
                     resumed_from=start)


@torch.no_grad()
def candidate_rays(occ: OccupancyGrid, origins: torch.Tensor, dirs: torch.Tensor, step: float, near: float,
                   chunk: int = 1 << 15) -> torch.Tensor:
    """Flat indices of the capture's rays that pass through the occupancy prior."""
    n, h, w = dirs.shape[:3]
    flat = dirs.reshape(-1, 3)
    img = torch.arange(n).repeat_interleave(h * w)
    prior = OccupancyGrid(occ.aabb, res=occ.res, prior=occ.prior)
    out = []
    for i in range(0, flat.shape[0], chunk):
        d = flat[i:i + chunk]
        o = origins[img[i:i + chunk]]
        cs = valid_samples(prior, o, d, step * 0.5, near)
        hit = torch.zeros(d.shape[0], dtype=torch.bool)
        hit[cs.ray] = True
        out.append(torch.nonzero(hit)[:, 0] + i)
    return torch.cat(out)


# ---- baking -----------------------------------------------------------------------------
@torch.no_grad()
def voxel_visibility(field, occ: OccupancyGrid, sampling: SamplingConfig, capture: Capture,
                     chunk_views: int = 4) -> torch.Tensor:
    """Largest coarse rendering weight any capture ray gives each coarse voxel (flat)."""
    vis = torch.zeros(occ.mask.numel())
    for i in range(0, capture.count, chunk_views):
        o, d, _ = camera_rays(capture.c2w[i:i + chunk_views], capture.intrinsics)
        o, d = o.reshape(-1, 3), d.reshape(-1, 3)
        cs = valid_samples(occ, o, d, sampling.step, sampling.near)
        if cs.count == 0:
            continue
        pos = o[cs.ray] + cs.t[:, None] * d[cs.ray]
        w = packed_weights(field.density(pos), sampling.step, cs.ray, o.shape[0])
        c, _ = occ.cell_index(pos)
        vis.scatter_reduce_(0, occ.flat_index(c), w, reduce="amax")
    return vis


@torch.no_grad()
def bake_tree(result: FitResult, capture: Capture, cfg: NerfFitConfig) -> NerfTree:
    """Bake the fitted field into a NerfTree over the voxels the capture can see."""
    occ = OccupancyGrid.from_state(result.occupancy.state_dict())
    if cfg.tree_visibility > 0:
        vis = voxel_visibility(result.field, occ, result.sampling, capture).reshape(occ.res) > cfg.tree_visibility
        vis = F.max_pool3d(vis[None, None].float(), 3, 1, 1)[0, 0] > 0
        occ.mask = occ.mask & vis
    tree = NerfTree.bake(result.field, occ, cfg.tree_subdiv)
    # A coarse voxel stays occupied only if one of its fine vertices is.
    sigma_min = -math.log(1.0 - cfg.occupancy_threshold) / result.sampling.step
    k3 = (cfg.tree_subdiv + 1) ** 3
    keep_brick = (tree.sigma_pool.reshape(-1, k3).exp().amax(1) > sigma_min)
    return compact_tree(tree, keep_brick)


def compact_tree(tree: NerfTree, keep_brick: torch.Tensor) -> NerfTree:
    k3 = (tree.subdiv + 1) ** 3
    old = torch.nonzero(tree.brick_index >= 0)[:, 0]
    order = tree.brick_index[old]
    kept = keep_brick[order]
    new_index = torch.full_like(tree.brick_index, -1)
    new_index[old[kept]] = torch.arange(int(kept.sum()))
    sel = order[kept]
    sig = tree.sigma_pool.reshape(-1, k3)[sel].reshape(-1)
    codes = tree.sh_codes.reshape(-1, k3, tree.sh_codes.shape[1])[sel].reshape(-1, tree.sh_codes.shape[1])
    occ = tree.occupancy
    occ.mask = (new_index >= 0).reshape(occ.res)
    return NerfTree(occ, tree.subdiv, new_index, sig, sh_codes=codes, sh_scale=tree.sh_scale, sh_offset=tree.sh_offset)


