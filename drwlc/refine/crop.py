"""The pixels refinement compares: a crop around the detection box, at one resolution a level,
and the rays through them for a 6-DoF pose, with their derivatives.

Pixels are in the project's continuous convention (`drwlc.geometry.intrinsics.Intrinsics`): pixel (i, j)
spans [i, i + 1) x [j, j + 1), its centre is (i + 0.5, j + 0.5).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from drwlc.geometry.intrinsics import Intrinsics
from drwlc.geometry.pose6d import pixel_ray, skew, so3_exp


@dataclass
class Crop:
    """A grid of (gh, gw) pixels: their centres `u`, `v` (gh, gw) in image pixels, the
    observed colours `image` (gh, gw, 3) in [0, 1] (the image's own pixels, or its area
    means over each cell of a coarser grid), and `ring` (gh, gw) bool: the pixels outside
    the detection box, where the background is seen."""

    u: np.ndarray
    v: np.ndarray
    image: np.ndarray
    ring: np.ndarray

    @property
    def shape(self) -> tuple[int, int]:
        return self.u.shape

    @property
    def size(self) -> int:
        return int(self.u.size)

    def camera_rays(self, intr: Intrinsics) -> tuple[np.ndarray, np.ndarray]:
        """Unit camera-space (OpenCV) directions (N, 3) through the pixels and their cross-product
        matrices (N, 3, 3); the same at every pose, so worked out once."""
        key = (intr.fx, intr.fy, intr.cx, intr.cy)
        if getattr(self, "_rays", None) is None or self._rays[0] != key:
            dc = pixel_ray(self.u.ravel(), self.v.ravel(), intr)
            self._rays = (key, dc, skew(dc))
        return self._rays[1], self._rays[2]


def crop_bounds(box, margin: float, width: int, height: int) -> tuple[int, int, int, int] | None:
    """Whole-pixel bounds (x0, y0, x1, y1) of box [x, y, w, h] grown by `margin` x its size on
    each side and clipped to the image; None if nothing of it is in the image."""
    x, y, w, h = (float(v) for v in box)
    if not all(math.isfinite(v) for v in (x, y, w, h)) or w <= 0 or h <= 0:
        return None
    x0, y0 = math.floor(x - margin * w), math.floor(y - margin * h)
    x1, y1 = math.ceil(x + w + margin * w), math.ceil(y + h + margin * h)
    x0, y0, x1, y1 = max(x0, 0), max(y0, 0), min(x1, width), min(y1, height)
    return (x0, y0, x1, y1) if x1 - x0 >= 2 and y1 - y0 >= 2 else None


def crop_level(image: np.ndarray, bounds, max_rays: int, box=None) -> Crop:
    """The crop `bounds` of a float image (H, W, 3): its own pixels, every k-th row and column
    so that at most `max_rays` remain. Each ray goes through a pixel's centre and meets that
    pixel's value: a coarser level samples the image more sparsely, never averages it (a ray
    is a point sample, an averaged cell is not, and the two disagree at the object's edges).
    `box` [x, y, w, h] (the detection) marks the ring of background pixels outside it."""
    x0, y0, x1, y1 = bounds
    stride = max(1, math.ceil(math.sqrt((x1 - x0) * (y1 - y0) / max_rays)))
    cols, rows = np.arange(x0, x1, stride), np.arange(y0, y1, stride)
    uu, vv = np.meshgrid(cols + 0.5, rows + 0.5)
    ring = np.zeros(uu.shape, bool)
    if box is not None:
        x, y, w, h = box
        ring = (uu < x) | (uu > x + w) | (vv < y) | (vv > y + h)
    return Crop(u=uu, v=vv, image=np.asarray(image[rows][:, cols], dtype=np.float64), ring=ring)


def object_rays(r: np.ndarray, t: np.ndarray, crop: Crop, intr: Intrinsics):
    """Rays through the crop's pixels for the object-to-camera pose (R, t) (OpenCV camera), in
    the object's frame (the NeRF's): origins o (N, 3), unit directions d (N, 3), and their
    derivatives dO, dD (N, 3, 6) with respect to the pose step xi = (omega, delta) of `step`.

    With x_cam = R x + t, a camera ray d_c is o = -R^T t, d = R^T d_c in the object. After the
    step R' = exp([omega]) R, t' = t + delta: d/d omega of d is R^T [d_c]x, of o is -R^T [t]x,
    and d/d delta of o is -R^T (d does not move with delta).
    """
    dc, dc_skew = crop.camera_rays(intr)
    rt = r.T
    o = np.broadcast_to(-rt @ t, (crop.size, 3))
    d = dc @ r  # = (R^T d_c) for each row
    d_o = np.empty((crop.size, 3, 6))
    d_o[:, :, :3] = -rt @ skew(t)
    d_o[:, :, 3:] = -rt
    d_d = np.zeros((crop.size, 3, 6))
    d_d[:, :, :3] = np.einsum("ij,njk->nik", rt, dc_skew)
    return np.ascontiguousarray(o), d, d_o, d_d


def step(r: np.ndarray, t: np.ndarray, xi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The pose after step xi = (omega (3), delta (3)): R' = exp([omega]) R, t' = t + delta."""
    return so3_exp(xi[:3]) @ r, t + xi[3:]


def anchor_at_box(o, d, d_o, d_d, box, lead: float):
    """The same rays, their origins moved to `lead` before where they enter the marched box.

    The renderer places a ray's samples at fixed steps from its box entry, so when a ray
    moves, its samples move with the entry point. A Jacobian that held the samples fixed in
    distance from the origin would instead slide them along the ray whenever the camera moves
    along it, and see the object change where the render does not: depth's derivative came
    out nearly twice the finite difference's and pointed elsewhere. With the origin at the
    entry minus `lead` (the entry's derivative included), the kernel's fixed samples are the
    renderer's. Rays that miss the box keep their origin.
    """
    lo, hi = np.asarray(box[0], dtype=np.float64), np.asarray(box[1], dtype=np.float64)
    safe = np.where(np.abs(d) < 1e-12, 1e-12, d)
    t_lo, t_hi = (lo - o) / safe, (hi - o) / safe
    t_near = np.minimum(t_lo, t_hi)
    axis = np.argmax(t_near, axis=1)
    rows = np.arange(o.shape[0])
    t_in = t_near[rows, axis]
    hit = (t_in < np.minimum(t_lo, t_hi).max(1) + 1e-9) & (t_in < np.maximum(t_lo, t_hi).min(1)) & (t_in > lead)
    # d t_in = -(d o_a + t_in d d_a) / d_a on the entry face (axis a).
    dt = -(d_o[rows, axis] + t_in[:, None] * d_d[rows, axis]) / safe[rows, axis][:, None]
    shift = (t_in - lead)[:, None]
    o2 = np.where(hit[:, None], o + shift * d, o)
    d_o2 = np.where(hit[:, None, None], d_o + d[:, :, None] * dt[:, None, :] + shift[:, :, None] * d_d, d_o)
    return o2, d_o2
