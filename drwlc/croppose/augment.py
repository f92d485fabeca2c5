"""A rendered crop made into a training input: composited on a background, partly occluded,
relit and noised, with the targets of what is still visible (`drwlc.croppose.loss`).

The renders stay clean in memory; each step composites them anew, so the network never sees the
same background, occluder or light twice for one render.
"""

from __future__ import annotations

import numpy as np

from drwlc.composite.backgrounds import background_crop
from drwlc.composite.light import colour_jitter, relight, shadow_gain
from drwlc.composite.noise import camera_noise
from drwlc.composite.occluders import occluder_mask, patch_from
from drwlc.composite.textures import texture
from drwlc.croppose.config import CropPoseConfig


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
        obj = relight(obj, rng, cfg.shade)
    a = alpha[..., None]
    canvas = obj.astype(np.float32) * a + background.astype(np.float32) * (1 - a)
    visible = alpha.copy()
    if cfg.occluder and rng.random() < cfg.occluder:
        mask = occluder_mask(size, alpha, rng)
        patch = texture(size, size, rng) if not photos or rng.random() < 0.3 else \
            patch_from(photos, size, size, rng, background)
        canvas[mask] = patch[mask]
        visible[mask] = 0.0
    if cfg.shadow and rng.random() < cfg.shadow:
        canvas *= shadow_gain(size, rng)[..., None]
    canvas = np.clip(np.round(canvas), 0, 255).astype(np.uint8)
    if cfg.noise:
        canvas = camera_noise(canvas, rng, cfg.noise)
    return canvas, visible
