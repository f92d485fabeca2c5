"""A rendered crop made into a training input: composited on a background, partly occluded,
relit and noised, with the targets of what is still visible (`drwlc.croppose.loss`).

The renders stay clean in memory; each step composites them anew, so the network never sees the
same background, occluder or light twice for one render.
"""

from __future__ import annotations

import cv2
import numpy as np

from drwlc.check.backgrounds import background_crop
from drwlc.check.composite import Cutout, blob_mask, camera_noise, patch_from, relight
from drwlc.check.config import CompositeConfig
from drwlc.croppose.config import CropPoseConfig
from drwlc.sim.textures import colour_jitter, texture


def occluder_mask(size: int, alpha: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """(size, size) bool: a blob or bar over a random part of the object (alpha > 0.5), a quarter to
    two thirds of the object's box across, entering from anywhere about it."""
    ys, xs = np.nonzero(alpha > 0.5)
    out = np.zeros((size, size), bool)
    if not len(xs):
        return out
    bw, bh = xs.max() - xs.min() + 1, ys.max() - ys.min() + 1
    w, h = max(2, int(bw * rng.uniform(0.25, 0.66))), max(2, int(bh * rng.uniform(0.25, 0.66)))
    k = int(rng.integers(len(xs)))
    x0, y0 = int(xs[k] - w // 2), int(ys[k] - h // 2)
    blob = blob_mask(h, w, rng)
    sx, sy = slice(max(x0, 0), min(x0 + w, size)), slice(max(y0, 0), min(y0 + h, size))
    out[sy, sx] = blob[sy.start - y0:sy.stop - y0, sx.start - x0:sx.stop - x0]
    return out


def shadow_gain(size: int, rng: np.random.Generator) -> np.ndarray:
    """(size, size) gain in (0, 1]: a blurred ellipse or half-plane darkened by 30-70%, a shadow
    something else casts over the scene and the object alike (the object stays visible)."""
    yy, xx = np.mgrid[0:size, 0:size] + 0.5
    if rng.random() < 0.5:
        cx, cy = rng.uniform(0, size, 2)
        rx, ry = rng.uniform(0.2, 0.6, 2) * size
        inside = ((xx - cx) / rx) ** 2 + ((yy - cy) / ry) ** 2 <= 1.0
    else:
        a = rng.uniform(0, 2 * np.pi)
        inside = (xx - size / 2) * np.cos(a) + (yy - size / 2) * np.sin(a) > rng.uniform(-0.3, 0.3) * size
    soft = cv2.GaussianBlur(inside.astype(np.float32), (0, 0), rng.uniform(0.5, 0.08 * size + 0.5))
    return 1.0 - rng.uniform(0.3, 0.7) * soft


def composite(rgb: np.ndarray, alpha: np.ndarray, photos: list, rng: np.random.Generator,
              cfg: CropPoseConfig) -> tuple[np.ndarray, np.ndarray]:
    """One crop: premultiplied render rgb (S, S, 3) float and alpha (S, S) -> the input (S, S, 3)
    uint8 and the visible alpha (S, S) float (alpha where no occluder covers it)."""
    size = rgb.shape[0]
    if not photos or rng.random() < cfg.procedural:
        background = texture(size, size, rng)
    else:
        background = background_crop(photos[int(rng.integers(len(photos)))], size, rng, 0.2)
    obj = np.clip(np.round(rgb / np.maximum(alpha, 1e-3)[..., None] * 255), 0, 255).astype(np.uint8)
    if cfg.light:
        obj = colour_jitter(obj, rng, rng.uniform(0, cfg.light))
    if cfg.shade:
        obj = relight(Cutout(obj, alpha > 0.5), rng, CompositeConfig(light=cfg.shade)).rgb
    a = alpha[..., None]
    canvas = obj.astype(np.float32) * a + background.astype(np.float32) * (1 - a)
    visible = alpha.copy()
    if cfg.occluder and rng.random() < cfg.occluder:
        mask = occluder_mask(size, alpha, rng)
        patch = texture(size, size, rng) if not photos or rng.random() < 0.3 else \
            patch_from(photos, size, size, size, rng, background)
        canvas[mask] = patch[mask]
        visible[mask] = 0.0
    if cfg.shadow and rng.random() < cfg.shadow:
        canvas *= shadow_gain(size, rng)[..., None]
    canvas = np.clip(np.round(canvas), 0, 255).astype(np.uint8)
    if cfg.noise:
        canvas = camera_noise(canvas, rng, cfg.noise)
    return canvas, visible
