"""Toy scenes for the NeRF tests: an analytic two-colour sphere and tiny captures of it."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import torch

from drwlc.core.io import write_png
from drwlc.formats.transforms_json import Frame, Transforms, write_transforms
from drwlc.geometry.viewpoint import rig_viewpoints, viewpoint_to_c2w
from drwlc.nerf.occupancy import OccupancyGrid
from drwlc.nerf.render import Renderer, SamplingConfig
from drwlc.nerf.sh import rgb_to_sh_dc

RADIUS = 0.3
BOX = [[-0.45, -0.45, -0.45], [0.45, 0.45, 0.45]]


class ToySphere:
    """A sphere of radius 0.3 at the origin: soft-edged density, red above z = 0, blue below.

    The soft edge (width ~ 0.01) keeps densities and hence renders smooth in the pose,
    which the pose-gradient test needs.
    """

    def __init__(self, centre=(0.0, 0.0, 0.0), sigma=200.0):
        self.aabb = torch.tensor(BOX)
        self.centre = torch.tensor(centre, dtype=torch.float32)
        self.sigma = sigma

    def density(self, x):
        r = (x - self.centre).norm(dim=-1)
        return self.sigma * torch.sigmoid((RADIUS - r) / 0.01)

    def query(self, x):
        top = torch.sigmoid((x[:, 2] - self.centre[2]) / 0.03)[:, None]
        rgb = top * torch.tensor([0.9, 0.15, 0.1]) + (1 - top) * torch.tensor([0.1, 0.2, 0.85])
        return self.density(x), rgb_to_sh_dc(rgb)

    def parameters(self):
        return []


def full_occupancy(res=16) -> OccupancyGrid:
    return OccupancyGrid(torch.tensor(BOX), res)


def toy_renderer(field=None, res=16, step=None) -> Renderer:
    occ = full_occupancy(res)
    s = SamplingConfig(step=float(step or occ.voxel.min()), pivot_threshold=1e-3, per_pivot=4, dilate=1,
                       max_pivots=3, near=0.05)
    return Renderer(field or ToySphere(), occ, s, background=(1.0, 1.0, 1.0))


def toy_viewpoints(radius=1.3):
    """16 views: 4 a loop at 0, 30 and 60 degrees of elevation and 4 from near the top."""
    vp = rig_viewpoints(radius, top_elevation=85.0, loop_cameras=4, top_cameras=4)
    vp[4:8, 0] += 45.0  # stagger the middle loop so the views cover more azimuths
    return vp


def write_capture(folder: Path, viewpoints=None, size=32, fov_deg=40.0, masks=False, sizes=None,
                  c2w_override: dict | None = None) -> Path:
    """Render the toy sphere into `folder` (images/NNN.png, transforms.json[, masks/NNN.png])."""
    folder = Path(folder)
    vp = toy_viewpoints() if viewpoints is None else np.asarray(viewpoints, dtype=np.float64)
    r = toy_renderer()
    frames = []
    for i, v in enumerate(vp):
        c2w = viewpoint_to_c2w(*v)
        if c2w_override and i in c2w_override:
            c2w = c2w_override[i]
        s = sizes[i] if sizes is not None else size
        out = r.render_c2w(torch.as_tensor(c2w, dtype=torch.float32)[None], s, fov_deg)
        write_png(folder / f"images/{i:03d}.png", (out.rgb[0].clamp(0, 1).numpy() * 255).round().astype(np.uint8))
        if masks:
            write_png(folder / f"masks/{i:03d}.png", ((out.alpha[0] > 0.5).numpy() * 255).astype(np.uint8))
        frames.append(Frame(file_path=f"images/{i:03d}.png", c2w=c2w))
    write_transforms(folder / "transforms.json", Transforms(math.radians(fov_deg), frames))
    return folder


# A fit small enough for tests (a few seconds on 2 cores) that still learns the toy.
TOY_FIT = {
    "grid_levels": [8, 16, 32], "grid_features": 2, "hidden": 32, "coarse_res": 24,
    "steps": 120, "batch_rays": 1024, "occupancy_interval": 8, "log_every": 20,
    "checkpoint_every": 1000, "tree_subdiv": 2, "hull_dilate_px": 1, "aabb_margin": 0.03,
    "hull_min_background_views": 2, "figure_count": 3, "appearance": False,
}
