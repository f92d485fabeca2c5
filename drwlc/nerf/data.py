"""Reading a capture for fitting: images, poses, intrinsics, with the checks nerf_fit needs.

Also the silhouette visual hull: the rig's backdrop is plain, so pixels far from the
backdrop colour are foreground; a voxel that projects onto the backdrop in several views
is empty. The hull gives the scene box (when not given) and the occupancy prior.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import torch
import torch.nn.functional as F

from drwlc.core.errors import InputError
from drwlc.core.io import read_mask, read_rgb
from drwlc.formats.transforms_json import read_transforms, rig_geometry
from drwlc.geometry.viewpoint import common_centre
from drwlc.nerf.rays import Intrinsics


@dataclass
class Capture:
    root: Path
    images: torch.Tensor       # (N, H, W, 3) float32 in [0, 1]
    c2w: torch.Tensor          # (N, 4, 4) float32
    fov_deg: float
    intrinsics: Intrinsics
    files: list[str]
    centre: np.ndarray         # the common point the cameras look at
    radius: float              # the rig radius (`drwlc.formats.transforms_json.rig_geometry`), scene units
    masks: torch.Tensor | None = None   # (N, H, W) bool, ground truth (held-out sets only)
    extra: dict = field(default_factory=dict)

    @property
    def count(self) -> int:
        return int(self.images.shape[0])


def load_capture(folder, min_frames: int = 8, centre_tolerance: float = 0.1, masks: bool = False) -> Capture:
    """Read `folder`/transforms.json and its images; InputError naming the problem."""
    root = Path(folder)
    tf_path = root / "transforms.json"
    if (root / "NO_GROUND_TRUTH").is_file() and not tf_path.is_file():
        raise InputError(f"{root}: no ground truth ({(root / 'NO_GROUND_TRUTH').read_text().strip()})")
    tf = read_transforms(tf_path)
    n = len(tf.frames)
    if n < min_frames:
        raise InputError(f"{tf_path}: {n} frames; fitting a NeRF needs at least {min_frames}")
    c2w = tf.c2w()
    if centre_tolerance is not None:
        p, dist = common_centre(c2w)
        rng = np.linalg.norm(c2w[:, :3, 3] - p, axis=1)
        rel = dist / np.maximum(rng, 1e-9)
        worst = int(np.argmax(rel))
        if not np.isfinite(rel[worst]) or rel[worst] > centre_tolerance:
            raise InputError(
                f"{tf_path}: poses do not look at a common centre: frames[{worst}] "
                f"({tf.frames[worst].file_path}) points {dist[worst]:.3g} away from the point "
                f"{np.round(p, 3).tolist()} the others look at (tolerance {centre_tolerance} x distance)")
    else:
        p = np.zeros(3)
    images, shape, mask_list = [], None, []
    for fr in tf.frames:
        img = read_rgb(root / fr.file_path)
        if shape is None:
            shape = img.shape
        elif img.shape != shape:
            raise InputError(f"{root / fr.file_path}: image size {img.shape[1]}x{img.shape[0]} differs "
                             f"from the capture's first image {shape[1]}x{shape[0]} (mixed sizes)")
        images.append(img)
        if masks:
            mp = root / "masks" / Path(fr.file_path).name
            m = read_mask(mp)
            if m.shape != img.shape[:2]:
                raise InputError(f"{mp}: mask size differs from its image")
            mask_list.append(m)
    h, w = shape[:2]
    intr = Intrinsics.from_fov((w, h), tf.fov_deg)
    return Capture(root=root, images=torch.from_numpy(np.stack(images)).float() / 255.0,
                   c2w=torch.from_numpy(c2w).float(), fov_deg=tf.fov_deg, intrinsics=intr,
                   files=[f.file_path for f in tf.frames], centre=p, radius=rig_geometry(tf_path)[0],
                   masks=torch.from_numpy(np.stack(mask_list)) if masks else None)


# ---- silhouettes and the visual hull --------------------------------------------------------
def backdrop_colour(images: torch.Tensor) -> torch.Tensor:
    """Per-image backdrop colour (N, 3): the median of the border pixels."""
    border = torch.cat([images[:, 0], images[:, -1], images[:, :, 0], images[:, :, -1]], 1)
    return border.median(1).values


def foreground_masks(images: torch.Tensor, threshold: float = 0.08, dilate_px: int = 2) -> torch.Tensor:
    """Pixels (N, H, W) whose colour differs from the image's backdrop by more than `threshold`."""
    bg = backdrop_colour(images)
    diff = (images - bg[:, None, None, :]).abs().amax(-1)
    m = diff > threshold
    if dilate_px > 0:
        k = 2 * dilate_px + 1
        m = F.max_pool2d(m[:, None].float(), k, 1, dilate_px)[:, 0] > 0
    return m


def project(points: torch.Tensor, c2w: torch.Tensor, intr: Intrinsics):
    """Pixel coordinates (col, row) (N, 2) of world points in one camera, and depth (N,) > 0 in front."""
    rot, o = c2w[:3, :3], c2w[:3, 3]
    pc = (points - o) @ rot
    z = -pc[:, 2]
    zs = z.clamp(min=1e-9)
    u = intr.fx * pc[:, 0] / zs + intr.cx
    v = -intr.fy * pc[:, 1] / zs + intr.cy
    return torch.stack([u, v], -1), z


def carve(points: torch.Tensor, masks: torch.Tensor, c2w: torch.Tensor, intr: Intrinsics,
          min_background_views: int = 3) -> torch.Tensor:
    """True for points (P, 3) that project onto the backdrop in fewer than `min_background_views` views."""
    bg_count = torch.zeros(points.shape[0], dtype=torch.int32)
    h, w = masks.shape[1:]
    for m, cam in zip(masks, c2w):
        uv, z = project(points, cam, intr)
        col, row = uv[:, 0].floor().long(), uv[:, 1].floor().long()
        seen = (z > 0) & (col >= 0) & (col < w) & (row >= 0) & (row < h)
        fg = m[row.clamp(0, h - 1), col.clamp(0, w - 1)]
        bg_count += (seen & ~fg).int()
    return bg_count < min_background_views


def estimate_aabb(capture: Capture, masks: torch.Tensor, margin: float, res: int = 96,
                  min_background_views: int = 3) -> torch.Tensor:
    """Scene box from the silhouettes' visual hull, grown by `margin` scene units."""
    c2w = capture.c2w
    centre = torch.as_tensor(capture.centre, dtype=torch.float32)
    dist = (c2w[:, :3, 3] - centre).norm(dim=1).min()
    half_fov = np.arctan(capture.intrinsics.width / 2.0 / capture.intrinsics.fx)
    half = float(dist * np.tan(half_fov))
    a = torch.linspace(-half, half, res)
    pts = torch.stack(torch.meshgrid(a, a, a, indexing="ij"), -1).reshape(-1, 3) + centre
    inside = carve(pts, masks, c2w, capture.intrinsics, min_background_views)
    if not inside.any():
        raise InputError(f"{capture.root}: no foreground found against the backdrop in the images "
                         f"(nothing to fit; set nerf_fit.aabb explicitly or check the capture)")
    p = pts[inside]
    step = 2 * half / (res - 1)
    lo = p.min(0).values - step - margin
    hi = p.max(0).values + step + margin
    return torch.stack([lo, hi])
