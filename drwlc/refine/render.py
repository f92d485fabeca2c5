"""Rendering the object at a 6-DoF pose through the NerfTree, for refinement, templates and figures."""

from __future__ import annotations

import numpy as np
import torch

from drwlc.geometry.intrinsics import Intrinsics
from drwlc.refine.crop import Crop, object_rays

BLACK = (0.0, 0.0, 0.0)  # renders on black are premultiplied: colour x opacity


def render_pose(renderer, r: np.ndarray, t: np.ndarray, intr: Intrinsics) -> tuple[np.ndarray, np.ndarray]:
    """The whole image (H, W) as the renderer sees the object at pose (R, t): premultiplied
    rgb (H, W, 3) and alpha (H, W), float, for figures and overlays."""
    uu, vv = np.meshgrid(np.arange(intr.width) + 0.5, np.arange(intr.height) + 0.5)
    o, d, _, _ = object_rays(r, t, Crop(uu, vv, None, np.zeros(uu.shape, bool)), intr)
    out = renderer.render_rays(torch.from_numpy(o).float(), torch.from_numpy(d).float(), BLACK)
    return (out["rgb"].numpy().reshape(intr.height, intr.width, 3),
            out["alpha"].numpy().reshape(intr.height, intr.width))
