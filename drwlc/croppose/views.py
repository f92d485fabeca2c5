"""Training crops rendered by the frozen NerfTree: the object at a random 6-DoF pose in a random
camera, cut out as evaluate cuts a detection (its box, jittered as a detector's boxes err, grown and
resampled to a square crop), with the visible mask and the object coordinates of every pixel.

A crop is a pinhole camera of its own (`crop_camera`): cutting and resampling a square of the image
only rescales and shifts the intrinsics, so a crop rendered directly in that camera is the crop of
the full image's render, and PnP on a crop's pixels mapped back to the image is exact.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch

from drwlc.geometry.boxes import mask_to_box
from drwlc.geometry.intrinsics import Intrinsics, focal_from_fov
from drwlc.geometry.pose6d import pixel_ray, pose_to_Rt

BLACK = (0.0, 0.0, 0.0)
MAX_ROUNDS = 5  # draws of a crop's pose before its silhouette may be empty


@dataclass(frozen=True)
class CropWindow:
    """A square window of an image: top-left (x0, y0) and side, continuous pixels (may leave the image)."""

    x0: float
    y0: float
    side: float

    def camera(self, intr: Intrinsics, size: int) -> Intrinsics:
        """The window resampled to size x size pixels, as a camera of its own."""
        k = size / self.side
        return Intrinsics(size, size, intr.fx * k, intr.fy * k, (intr.cx - self.x0) * k, (intr.cy - self.y0) * k)

    def to_image(self, u: np.ndarray, v: np.ndarray, size: int) -> tuple[np.ndarray, np.ndarray]:
        """Crop pixels (size x size grid, continuous) back to image pixels."""
        k = self.side / size
        return self.x0 + u * k, self.y0 + v * k


def crop_window(box, margin: float) -> CropWindow:
    """The square about box [x, y, w, h]: its larger side grown by `margin` of it on each side."""
    x, y, w, h = (float(b) for b in box)
    side = max(w, h) * (1.0 + 2.0 * margin)
    return CropWindow(x + w / 2 - side / 2, y + h / 2 - side / 2, side)


def camera_rays(r: np.ndarray, t: np.ndarray, intr: Intrinsics) -> tuple[np.ndarray, np.ndarray]:
    """Rays (H*W, 3) through every pixel centre of `intr`'s image, in the object's frame, for the
    object-to-camera pose (R, t): origins -R^T t and unit directions R^T d_c."""
    uu, vv = np.meshgrid(np.arange(intr.width) + 0.5, np.arange(intr.height) + 0.5)
    d = pixel_ray(uu.ravel(), vv.ravel(), intr) @ r
    return np.broadcast_to(-r.T @ t, d.shape), d


def render_cameras(renderer, poses: list, cameras: list[Intrinsics]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Premultiplied rgb (N, H, W, 3), alpha (N, H, W) and object-frame surface points (N, H, W, 3)
    (the ray's expected hit: origin + depth x direction; 0 where nothing is hit) of N same-size
    cameras, in one renderer call."""
    rays = [camera_rays(r, t, k) for (r, t), k in zip(poses, cameras)]
    o = torch.from_numpy(np.concatenate([a for a, _ in rays])).float()
    d = torch.from_numpy(np.concatenate([b for _, b in rays])).float()
    with torch.no_grad():
        out = renderer.render_rays(o, d, BLACK)
    n, h, w = len(poses), cameras[0].height, cameras[0].width
    points = (o + out["depth"][:, None] * d) * (out["alpha"][:, None] > 1e-4)
    return (out["rgb"].numpy().reshape(n, h, w, 3), out["alpha"].numpy().reshape(n, h, w),
            points.numpy().reshape(n, h, w, 3))


@dataclass(frozen=True)
class PoseDistribution:
    """Where training crops come from: viewpoints over the upper hemisphere, distances
    `gamma` (scene units), camera roll within +-`roll_deg`, the object anywhere in a
    `image_px`-wide image of field of view in `fov_deg`, and the detector's box error:
    centre shifts (share of the box side, normal sigma) and side scales (log-normal sigma)."""

    gamma: tuple[float, float]
    roll_deg: float
    fov_deg: tuple[float, float] = (40.0, 75.0)
    image_px: int = 640
    box_shift: float = 0.05
    box_scale: float = 0.08

    def draw(self, rng: np.random.Generator, n: int) -> list[tuple[np.ndarray, np.ndarray, Intrinsics]]:
        """n (R, t, image camera) with the object's centre inside the image's middle 80%."""
        out = []
        for _ in range(n):
            w = self.image_px
            h = int(round(w * 0.75))
            f = focal_from_fov(rng.uniform(*self.fov_deg), w)
            intr = Intrinsics(w, h, f, f, w / 2, h / 2)
            u, v = rng.uniform(0.1 * w, 0.9 * w), rng.uniform(0.1 * h, 0.9 * h)
            gamma = float(np.exp(rng.uniform(*np.log(self.gamma))))
            theta, phi = rng.uniform(0.0, 360.0), np.degrees(np.arcsin(rng.uniform(0.0, 1.0)))
            r, t = pose_to_Rt(theta, phi, gamma, rng.uniform(-self.roll_deg, self.roll_deg), u, v, intr)
            out.append((r, t, intr))
        return out

    def jitter(self, box, rng: np.random.Generator) -> list[float]:
        x, y, w, h = box
        side = max(w, h)
        cx, cy = x + w / 2 + rng.normal(0, self.box_shift) * side, y + h / 2 + rng.normal(0, self.box_shift) * side
        w, h = w * np.exp(rng.normal(0, self.box_scale)), h * np.exp(rng.normal(0, self.box_scale))
        return [cx - w / 2, cy - h / 2, w, h]


def bounding_window(r: np.ndarray, t: np.ndarray, intr: Intrinsics, radius: float) -> CropWindow:
    """A square window holding the projection of the sphere of `radius` about the object's centre."""
    z = max(float(t[2]), 1e-6)
    u, v = intr.fx * t[0] / z + intr.cx, intr.fy * t[1] / z + intr.cy
    side = 2.4 * radius * intr.fx / z
    return CropWindow(u - side / 2, v - side / 2, side)


@dataclass
class CropBatch:
    """Rendered training crops: rgb (N, S, S, 3) premultiplied, alpha (N, S, S), object points
    (N, S, S, 3), and each crop's pose (N, 3, 3), (N, 3) and camera."""

    rgb: np.ndarray
    alpha: np.ndarray
    points: np.ndarray
    r: np.ndarray
    t: np.ndarray
    cameras: list


def render_crops(renderer, dist: PoseDistribution, rng: np.random.Generator, n: int, size: int, margin: float,
                 radius: float, probe_px: int = 32) -> CropBatch:
    """n crops as evaluate cuts them: a coarse render finds the object's silhouette box in its
    image, the box is jittered (`PoseDistribution.jitter`), grown by `margin` and rendered at `size`.
    Poses whose silhouette is empty are drawn again, up to `MAX_ROUNDS` times; the rest are cut
    about the object's bounding sphere (a NeRF fitted to nothing still trains, to nothing)."""
    kept = []
    for round_ in range(MAX_ROUNDS):
        if len(kept) >= n:
            break
        draws = dist.draw(rng, n - len(kept))
        windows = [bounding_window(r, t, k, radius) for r, t, k in draws]
        probes = [w.camera(k, probe_px) for w, (_, _, k) in zip(windows, draws)]
        _, alpha, _ = render_cameras(renderer, [(r, t) for r, t, _ in draws], probes)
        for (r, t, k), w, a in zip(draws, windows, alpha):
            box = mask_to_box(a > 0.5)
            if box is None or min(box[2], box[3]) < 2:
                if round_ < MAX_ROUNDS - 1:
                    continue
                box = [probe_px / 6, probe_px / 6, probe_px * 2 / 3, probe_px * 2 / 3]
            u, v = w.to_image(np.array([box[0], box[0] + box[2]]), np.array([box[1], box[1] + box[3]]), probe_px)
            image_box = [u[0], v[0], u[1] - u[0], v[1] - v[0]]
            kept.append((r, t, crop_window(dist.jitter(image_box, rng), margin).camera(k, size)))
    poses = [(r, t) for r, t, _ in kept]
    cameras = [c for _, _, c in kept]
    rgb, alpha, points = render_cameras(renderer, poses, cameras)
    return CropBatch(rgb.astype(np.float32), alpha.astype(np.float32), points.astype(np.float32),
                     np.stack([r for r, _ in poses]), np.stack([t for _, t in poses]), cameras)
