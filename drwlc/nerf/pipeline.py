"""The nerf_fit stage end to end: check the capture, fit, bake, report, write atomically.

Nothing is written under `out` or the metrics / figure paths unless every step succeeds:
the fitted folder is assembled in a temporary directory and renamed into place, the metrics
and figure are written by atomic renames after it. The only thing a failed run leaves is
the resumable checkpoint in `resume_dir`, which is not an output. The figures: held-out views
(heldout.png) and one rig view relit under four lights (relit.png, `drwlc.nerf.relight`).
"""

from __future__ import annotations

import time
from pathlib import Path

import torch

from drwlc.core.config import to_dict
from drwlc.core.errors import InputError
from drwlc.core.io import atomic_dir, write_json
from drwlc.core.machine import STAGE_THREADS
from drwlc.nerf import march
from drwlc.nerf.artifact import write_artifact
from drwlc.nerf.config import NerfFitConfig
from drwlc.nerf.data import load_capture
from drwlc.nerf.relight import relit_figure, rig_light
from drwlc.nerf.report import evaluate, heldout_available, heldout_figure, load_heldout, no_heldout_figure
from drwlc.nerf.train import bake_tree, fit, select_device
from drwlc.training.checkpoint import clear_resume
from drwlc.training.log import write_curve


def run_nerf_fit(cfg: NerfFitConfig, rig, heldout, out, reports, resume_dir, progress: bool = True) -> dict:
    """Fit the NeRF to `rig`, write `out` (tree + network + meta) and `reports` (metrics, curve,
    figure); returns the metrics. The fit checkpoints into `resume_dir` (removed on success)."""
    torch.set_num_threads(STAGE_THREADS)
    # The samplers index CPU tensors throughout, so `auto` means the CPU here and an explicit
    # CUDA device is refused plainly rather than half-used.
    if cfg.device != "auto" and select_device(cfg.device).type != "cpu":
        raise InputError(f"params.yaml: nerf_fit.device={cfg.device!r}: this build of nerf_fit runs on the CPU only")
    rig, heldout, out, reports = Path(rig), Path(heldout), Path(out), Path(reports)
    t0 = time.perf_counter()
    compiling = march.compile_in_background()  # on the core the fit leaves idle
    capture = load_capture(rig, cfg.min_frames, cfg.centre_tolerance)
    # Check the held-out set before spending minutes on the fit.
    held = load_heldout(heldout) if heldout_available(heldout) else None
    capture_light = rig_light(rig)  # the light baked into the capture, for relit.png

    resume = Path(resume_dir)
    result = fit(capture, cfg, resume_dir=resume, progress=progress)
    fit_seconds = result.train_seconds
    t_bake = time.perf_counter()
    tree = bake_tree(result, capture, cfg)
    bake_seconds = time.perf_counter() - t_bake

    from drwlc.nerf.render import Renderer

    sampling = result.sampling
    net_r = Renderer(result.field.eval().requires_grad_(False), result.occupancy, sampling, background=(1.0, 1.0, 1.0))
    tree_r = Renderer(tree, tree.occupancy, sampling, background=(1.0, 1.0, 1.0))
    metrics = {"fit_seconds": round(fit_seconds, 1), "bake_seconds": round(bake_seconds, 1),
               "steps": cfg.steps, "resumed_from": result.resumed_from,
               "train_psnr": round(result.history[-1]["psnr"], 3) if result.history else None,
               "tree_bricks": tree.bricks, "heldout_views": 0}
    tree_eval = None
    if compiling is not None:
        compiling.wait()  # the cache is complete: the warm-up below loads it
    warm_up(tree_r, capture)  # the marcher compiles on its first call: time renders, not the JIT
    if held is not None:
        net_eval = evaluate(net_r, held, cfg.report_batch)
        tree_eval = evaluate(tree_r, held, cfg.report_batch)
        metrics.update({"heldout_views": held.count,
                        "network": {k: round(net_eval[k], 4) for k in ("psnr", "ssim", "mask_iou")},
                        "tree": {k: round(tree_eval[k], 4) for k in ("psnr", "ssim", "mask_iou")},
                        "tree_minus_network_psnr": round(tree_eval["psnr"] - net_eval["psnr"], 3),
                        "network_ms_per_view": round(net_eval["ms_per_view"], 1)})
        ms = tree_eval["ms_per_view"]
    else:
        ms = _time_tree(tree_r, capture)
    # Timed at the rig's size; the key name says 128 because that is the default capture size.
    metrics["tree_ms_per_view_128"] = round(ms, 1)
    metrics["image_size"] = capture.intrinsics.width

    meta = {"fov_deg": capture.fov_deg, "rig_radius": capture.radius,
            "image_size": [capture.intrinsics.width, capture.intrinsics.height],
            "centre": [float(v) for v in capture.centre], "aabb": result.field.aabb.tolist(),
            "frames": capture.count, "config": to_dict(cfg),
            # No timings: two runs of one commit write the same bytes (they go to the metrics).
            "fit": {k: metrics[k] for k in ("steps", "train_psnr")}}
    with atomic_dir(out) as tmp:
        write_artifact(tmp, tree, result.field, result.occupancy, sampling, meta, result.log_gain)

    reports.mkdir(parents=True, exist_ok=True)
    with atomic_dir(reports / "live") as tmp:
        write_curve(result.history, tmp)
    if held is not None:
        write_json(reports / "heldout_per_view.json", {"tree": tree_eval["per_view"], "network": net_eval["per_view"]})
        if cfg.figure_count > 0:
            heldout_figure(held, tree_eval["rgb"], tree_eval["per_view"], reports / "heldout.png", cfg.figure_count)
        else:
            no_heldout_figure(reports / "heldout.png", "nerf_fit.figure_count: 0")
    else:
        # The declared outputs exist whatever the capture, so `dvc repro` goes through.
        metrics["note"] = f"{heldout}: no held-out frames with ground truth; held-out metrics skipped"
        write_json(reports / "heldout_per_view.json", {"tree": [], "network": [], "note": metrics["note"]})
        no_heldout_figure(reports / "heldout.png", metrics["note"])
    # A declared plot: written whatever figure_count (one view, cheap).
    metrics.update(relit_figure(tree_r, capture.c2w, capture.intrinsics, capture_light, reports / "relit.png"))
    metrics["stage_seconds"] = round(time.perf_counter() - t0, 1)
    write_json(reports / "metrics.json", metrics)
    clear_resume(resume)
    return metrics


@torch.no_grad()
def warm_up(renderer, capture) -> None:
    """One small render, so the marcher's compilation and lazy pools are not timed."""
    renderer.render_c2w(capture.c2w[:1], (capture.intrinsics.width, capture.intrinsics.height),
                        intrinsics=capture.intrinsics, batch_size=1)


@torch.no_grad()
def _time_tree(renderer, capture, views: int = 8) -> float:
    t = time.perf_counter()
    renderer.render_c2w(capture.c2w[:views], (capture.intrinsics.width, capture.intrinsics.height),
                        intrinsics=capture.intrinsics, batch_size=views)
    return (time.perf_counter() - t) * 1000.0 / min(views, capture.count)
