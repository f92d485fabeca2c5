"""Rendering the views: any renderer's images and opacities written as a watch folder, atomically."""

from __future__ import annotations

import contextlib
import csv
import io
import os
from pathlib import Path
from typing import Mapping, Protocol

import numpy as np
from tqdm import tqdm

from drwlc.core.errors import InputError
from drwlc.core.forked import forked_map
from drwlc.core.io import atomic_dir, atomic_write_text, write_json, write_png
from drwlc.watch.config import check_render_args
from drwlc.watch.folder import CSV_COLUMNS, META_FILE, VIEWPOINTS_FILE


class Renderer(Protocol):
    """What watch needs of a renderer (the fitted NeRF, or a fake in tests).

    `render_viewpoints` takes an (N, 3) float64 numpy array of (theta, phi, gamma), the
    square image size, the field of view in degrees and its camera batch size, and returns
    an object with `rgb` and `alpha` attributes (drwlc.nerf's RenderResult), a mapping
    with those keys, or a tuple (rgb, alpha, depth): rgb (N, H, W, 3) floats in [0, 1]
    composited on white, alpha (N, H, W) in [0, 1]; numpy arrays or torch tensors.
    """

    def render_viewpoints(self, viewpoints, size, fov_deg, batch_size): ...


def _numpy(x) -> np.ndarray:
    if hasattr(x, "detach"):
        x = x.detach().cpu().numpy()
    return np.asarray(x)


def _to_uint8(x: np.ndarray) -> np.ndarray:
    return np.clip(np.round(x.astype(np.float32) * 255.0), 0, 255).astype(np.uint8)


def file_name(index: int) -> str:
    return f"images/{index:06d}.png"


def alpha_name(index: int) -> str:
    return f"alpha/{index:06d}.png"


def _render_batch(state, start: int) -> list[tuple]:
    """Render the batch of `state`'s viewpoints from `start` and write its images into the folder;
    returns its rows of viewpoints.csv."""
    renderer, vp, size, fov_deg, batch_size, folder = state
    chunk = vp[start:start + batch_size]
    out = renderer.render_viewpoints(chunk, size=size, fov_deg=fov_deg, batch_size=batch_size)
    if hasattr(out, "rgb") and hasattr(out, "alpha"):  # drwlc.nerf's RenderResult
        rgb, alpha = out.rgb, out.alpha
    elif isinstance(out, Mapping):
        rgb, alpha = out["rgb"], out["alpha"]
    else:
        rgb, alpha = out[0], out[1]
    rgb, alpha = _numpy(rgb), _numpy(alpha)
    if rgb.ndim != 4 or rgb.shape[0] != len(chunk) or rgb.shape[-1] != 3:
        raise ValueError(f"renderer returned rgb of shape {rgb.shape} for {len(chunk)} viewpoints")
    if alpha.ndim == 4 and alpha.shape[-1] == 1:
        alpha = alpha[..., 0]
    if alpha.shape != rgb.shape[:3]:
        raise ValueError(f"renderer returned alpha of shape {alpha.shape}, rgb {rgb.shape}")
    rows = []
    for j in range(len(chunk)):
        i = start + j
        if not (np.all(np.isfinite(rgb[j])) and np.all(np.isfinite(alpha[j]))):
            theta, phi, gamma = chunk[j]
            raise InputError(f"watch: the renderer produced non-finite values at viewpoint {i} "
                             f"(theta={theta:g}, phi={phi:g}, gamma={gamma:g})")
        write_png(folder / file_name(i), _to_uint8(rgb[j]))
        write_png(folder / alpha_name(i), _to_uint8(alpha[j]))
        rows.append((i, file_name(i), *(float(v) for v in chunk[j])))
    return rows


def render_views(renderer: Renderer, viewpoints, size: int, fov_deg: float, batch_size: int,
                 out_dir: str | os.PathLike, meta: dict | None = None, progress: bool = True,
                 workers: int = 1) -> Path:
    """Render every viewpoint in batches and write the watch folder atomically.

    The folder replaces `out_dir` only when every render has been written; a failure
    leaves an earlier `out_dir` as it was. With `workers` > 1 the batches are shared by
    that many forked processes (`drwlc.core.forked`), each rendering whole batches as one
    process would: the same bytes at any count. Returns `out_dir`.
    """
    vp = np.asarray(viewpoints, dtype=np.float64)
    if vp.ndim != 2 or vp.shape[1] != 3 or len(vp) == 0:
        raise InputError(f"watch: viewpoints must be a non-empty (N, 3) array, got shape {vp.shape}")
    check_render_args(size, fov_deg, batch_size, "watch")
    out_dir = Path(out_dir)
    try:
        import torch

        no_grad = torch.no_grad()
    except ImportError:  # a renderer without torch
        no_grad = contextlib.nullcontext()
    starts = list(range(0, len(vp), batch_size))
    with atomic_dir(out_dir) as tmp, no_grad, tqdm(total=len(vp), desc="watch", unit="view",
                                                   disable=not progress) as bar:
        batches = forked_map(_render_batch, (renderer, vp, size, fov_deg, batch_size, tmp), starts, workers,
                             progress=lambda _: bar.update(min(batch_size, len(vp) - bar.n)))
        rows = [row for batch in batches for row in batch]
        buf = io.StringIO()
        writer = csv.writer(buf, lineterminator="\n")
        writer.writerow(CSV_COLUMNS)
        for i, name, theta, phi, gamma in rows:
            writer.writerow([i, name, repr(theta), repr(phi), repr(gamma)])
        atomic_write_text(tmp / VIEWPOINTS_FILE, buf.getvalue())
        write_json(tmp / META_FILE, {**(meta or {}), "count": len(rows), "size": size,
                                     "fov_deg": float(fov_deg)})
    return out_dir
