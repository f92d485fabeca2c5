"""Camera noise: a sensor's grain over a whole image."""

from __future__ import annotations

import numpy as np


def camera_noise(canvas: np.ndarray, rng: np.random.Generator, strength: float) -> np.ndarray:
    """Sensor noise over the whole image: Gaussian with std in [0, strength] of full scale, part
    of it shared by the channels (luminance grain), the rest per channel (chroma)."""
    std = rng.uniform(0, strength) * 255.0
    luma = rng.uniform(0, 1)
    shape = canvas.shape
    n = luma * rng.standard_normal(shape[:2] + (1,)) + (1 - luma) * rng.standard_normal(shape)
    return np.clip(np.round(canvas.astype(np.float32) + std * n.astype(np.float32)), 0, 255).astype(np.uint8)
