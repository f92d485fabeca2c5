"""Fitting the field to a capture, then baking the NerfTree.

`fit` trains a `GridField` on the capture's rays with valid + pivotal sampling against the
white backdrop: the backdrop is the renderer's background colour, so the field learns the
object only. Per-image colour gains (normalised to a geometric mean of 1 over the capture)
absorb each camera's exposure and white balance. A checkpoint is written atomically every
`checkpoint_every` steps and continued under the one resume policy (`drwlc.training.checkpoint`).
"""

from __future__ import annotations

import hashlib
import math
import shutil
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
from drwlc.training.checkpoint import resume_state, save_checkpoint
from drwlc.training.schedule import Schedule
from drwlc.training.step import optimiser_step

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


def fit(capture: Capture, cfg: NerfFitConfig, resume_dir: Path | None = None, progress: bool = True) -> FitResult:
    """Train the network field on `capture`; resumable from `resume_dir`/checkpoint.pt.

    The curve is kept in `FitResult.history` (and in the checkpoint, so a resumed run has all
    of it); `drwlc.training.log.write_curve` logs it with dvclive afterwards. dvclive is not used during the fit
    because importing it (it imports dvc) slowed the training loop several-fold on 2 cores.
    """
    torch.manual_seed(cfg.seed)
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

    n, h, w = capture.images.shape[:3]
    o_img, d_img, _ = camera_rays(capture.c2w, capture.intrinsics)
    origins = capture.c2w[:, :3, 3]
    dirs = d_img.reshape(-1, 3)
    pixels = capture.images.reshape(-1, 3)
    cand = candidate_rays(occ, origins, d_img, step_len, sampling.near)
    if cand.numel() == 0:
        raise InputError(f"{capture.root}: no camera ray meets the scene box {aabb.tolist()} "
                         "(check poses / nerf_fit.aabb)")

    log_gain = torch.zeros(n, 3, requires_grad=True)
    groups = [{"params": field.grid_parameters(), "lr": cfg.lr_grid, "eps": 1e-15},
              {"params": field.mlp_parameters(), "lr": cfg.lr_mlp}]
    if cfg.appearance:
        groups.append({"params": [log_gain], "lr": 1e-3})
    opt = torch.optim.Adam(groups, betas=(0.9, 0.99))
    base_lrs = [g["lr"] for g in opt.param_groups]

    fp = fingerprint(capture)
    start, history, elapsed, bounds, ema_mse = 0, [], 0.0, None, None
    ckpt_path = Path(resume_dir) / CHECKPOINT if resume_dir else None
    ck = resume_state(ckpt_path, CHECKPOINT_FORMAT, to_dict(cfg), fp, cfg.steps, "nerf_fit", cfg.EXECUTION,
                      data="another capture") if ckpt_path is not None else None
    if ck is not None:
        field.load_state_dict(ck["field"])
        opt.load_state_dict(ck["optimizer"])
        with torch.no_grad():
            log_gain.copy_(ck["log_gain"])
        occ = OccupancyGrid.from_state(ck["occupancy"])
        renderer.occupancy = occ
        gen.set_state(ck["generator"])
        start, history, elapsed = ck["step"], ck["history"], ck["elapsed"]
        bounds = ck.get("bounds")
        ema_mse = ck.get("ema_mse")  # the logged PSNR's running mean, so the curve and meta match too
    resumed_from = start

    t_start = time.perf_counter() - elapsed
    bar = tqdm(range(start, cfg.steps), initial=start, total=cfg.steps, desc="nerf_fit", unit="step",
               disable=not progress, mininterval=1.0)
    schedule = Schedule(cfg.steps, min_ratio=cfg.lr_min_ratio, shape="exponential")
    params = [p for g in opt.param_groups for p in g["params"]]
    for step in bar:
        schedule.apply(opt, base_lrs, step)
        if step % cfg.occupancy_interval == 0:
            occ.update(field, cfg.occupancy_momentum, cfg.occupancy_threshold, step_len, generator=gen)
        # Bounds follow the occupancy every `bounds_every` updates; a resumed run restores the
        # bounds it was using, so it continues exactly as the uninterrupted run would.
        if bounds is None or step % (cfg.occupancy_interval * cfg.bounds_every) == 0:
            bounds = [b.reshape(-1) for b in ray_bounds(occ, capture.c2w, capture.intrinsics, sampling.near)]
        sel = cand[torch.randint(0, cand.numel(), (cfg.batch_rays,), generator=gen)]
        img = sel // (h * w)
        out = renderer.render_rays(origins[img], dirs[sel], t_lo=bounds[0][sel], t_hi=bounds[1][sel],
                                   train=True, generator=gen)
        pred = out["rgb"]
        if cfg.appearance:
            gain = torch.exp(log_gain - log_gain.mean(0, keepdim=True))
            pred = (pred * gain[img]).clamp(max=1.0)
        mse = F.mse_loss(pred, pixels[sel])
        loss = mse
        optimiser_step(loss, opt, params, 0.0, {"loss": float(loss.detach())}, "nerf_fit", step + 1,
                       "nothing was written (lower nerf_fit.lr_grid / lr_mlp or check the capture images)")
        m = float(mse.detach())
        ema_mse = m if ema_mse is None else 0.9 * ema_mse + 0.1 * m
        if step % cfg.log_every == 0 or step == cfg.steps - 1:
            p = psnr_from_mse(ema_mse)
            bar.set_postfix(loss=f"{m:.5f}", psnr=f"{p:.2f}", occ=f"{occ.occupied_fraction:.3f}",
                            fine=out["n_fine"])
            history.append({"step": step, "loss": m, "psnr": p})
        if ckpt_path is not None and ((step + 1) % cfg.checkpoint_every == 0) and step + 1 < cfg.steps:
            save_checkpoint(ckpt_path, {
                "format": CHECKPOINT_FORMAT, "config": to_dict(cfg), "fingerprint": fp, "step": step + 1,
                "field": field.state_dict(), "optimizer": opt.state_dict(), "log_gain": log_gain.detach(),
                "occupancy": occ.state_dict(), "generator": gen.get_state(), "history": history,
                "elapsed": time.perf_counter() - t_start, "bounds": bounds, "ema_mse": ema_mse})
    bar.close()
    return FitResult(field=field, occupancy=occ, sampling=sampling, log_gain=log_gain.detach(),
                     steps=cfg.steps, train_seconds=time.perf_counter() - t_start, history=history,
                     resumed_from=resumed_from)


def clear_checkpoint(resume_dir: Path | None) -> None:
    if resume_dir is not None:
        shutil.rmtree(resume_dir, ignore_errors=True)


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


