"""Camera rays in the project's pixel convention, and ray / box intersection.

Pixel (i, j) (column i, row j from the top) has its centre at (i + 0.5, j + 0.5); its
camera-space direction is ((i + 0.5 - cx) / fx, -(j + 0.5 - cy) / fy, -1) (OpenGL axes,
camera looking down -z), rotated into the world by c2w[:3, :3]. Everything is torch and
differentiable with respect to the camera-to-world matrices.
"""

from __future__ import annotations

import torch

from drwlc.geometry.intrinsics import Intrinsics  # noqa: F401  (the camera model lives with the poses)


def camera_directions(intr: Intrinsics, dtype=torch.float32, device=None) -> torch.Tensor:
    """Camera-space directions (H, W, 3) with z = -1 (so ray parameter = z-depth)."""
    i = torch.arange(intr.width, dtype=dtype, device=device) + 0.5
    j = torch.arange(intr.height, dtype=dtype, device=device) + 0.5
    jj, ii = torch.meshgrid(j, i, indexing="ij")
    return torch.stack([(ii - intr.cx) / intr.fx, -(jj - intr.cy) / intr.fy, -torch.ones_like(ii)], -1)


def camera_rays(c2w: torch.Tensor, intr: Intrinsics):
    """World rays for cameras (B, 4, 4): origins (B, H, W, 3), unit directions (B, H, W, 3)
    and `zscale` (H, W): z-depth = t * zscale for a point at distance t along the ray."""
    dirs_cam = camera_directions(intr, dtype=c2w.dtype, device=c2w.device)
    norm = dirs_cam.norm(dim=-1, keepdim=True)
    unit = dirs_cam / norm
    rot = c2w[:, :3, :3]
    d = torch.einsum("bij,hwj->bhwi", rot, unit)
    o = c2w[:, None, None, :3, 3].expand_as(d)
    return o, d, (1.0 / norm[..., 0])


def intersect_aabb(o: torch.Tensor, d: torch.Tensor, aabb: torch.Tensor, near: float = 0.0):
    """Slab test: entry and exit distances (R,), and whether the ray meets the box."""
    inv = 1.0 / torch.where(d.abs() < 1e-12, torch.full_like(d, 1e-12), d)
    t_a = (aabb[0] - o) * inv
    t_b = (aabb[1] - o) * inv
    t0 = torch.minimum(t_a, t_b).amax(-1).clamp(min=near)
    t1 = torch.maximum(t_a, t_b).amin(-1)
    return t0, t1, t1 > t0
