"""The watch stage: the strategy's viewpoints rendered by the NerfTree."""

from __future__ import annotations

from pathlib import Path

from drwlc.core.machine import STAGE_THREADS
from drwlc.formats.transforms_json import rig_geometry
from drwlc.watch.config import WatchConfig
from drwlc.watch.render import render_views


def run_watch(cfg: WatchConfig, nerf, rig, out, progress: bool = True, workers: int = 1) -> int:
    """The watch stage: the strategy's viewpoints rendered by the NerfTree in `nerf` into `out`;
    null gamma / fov_deg come from the rig capture in `rig`; `workers` processes render whole batches
    (the same bytes at any count). Returns the number of views."""
    import torch

    from drwlc.nerf import load_renderer, read_meta  # lazy: torch and the NeRF only when rendering

    if cfg.gamma is None or cfg.fov_deg is None:
        cfg = cfg.resolve(*rig_geometry(Path(rig) / "transforms.json"))
    viewpoints = cfg.viewpoints()
    # One thread: the renderer gains little from a second and loses 5-20x when the other core is
    # busy (OpenMP spinning; measured 44 vs 213-993 ms a view); `workers` processes share the batches.
    torch.set_num_threads(STAGE_THREADS)
    render_views(load_renderer(nerf), viewpoints, cfg.size, cfg.fov_deg, cfg.batch_size, out,
                 meta={"strategy": cfg.strategy, "theta_step": cfg.theta_step, "phi_step": cfg.phi_step,
                       "gamma": cfg.gamma, "seed": cfg.seed, "random_distribution": cfg.random_distribution,
                       "nerf_id": read_meta(nerf).get("nerf_id")},
                 progress=progress, workers=workers)
    return len(viewpoints)
