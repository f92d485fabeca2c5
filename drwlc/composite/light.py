"""Other light on an object or a scene: colour jitter, a light from one side across the object, a
soft shadow something else casts."""

from __future__ import annotations

import cv2
import numpy as np


def colour_jitter(rgb: np.ndarray, rng: np.random.Generator, strength: float) -> np.ndarray:
    """Brightness, contrast, saturation and hue of a uint8 RGB image jittered by up to `strength`
    (0: unchanged; 1: brightness and contrast x [0, 2], saturation x [0, 2], hue +- 90 deg)."""
    if strength <= 0:
        return rgb
    x = rgb.astype(np.float32)
    mean = x.mean()
    x = (x - mean) * rng.uniform(1 - strength, 1 + strength) + mean * rng.uniform(1 - strength, 1 + strength)
    gray = x.mean(-1, keepdims=True)
    x = gray + (x - gray) * rng.uniform(1 - strength, 1 + strength)
    x = np.clip(np.round(x), 0, 255).astype(np.uint8)
    shift = int(round(rng.uniform(-strength, strength) * 45))  # OpenCV hue runs 0..179 (2 deg a unit)
    if shift:
        hsv = cv2.cvtColor(x, cv2.COLOR_RGB2HSV)
        hsv[..., 0] = ((hsv[..., 0].astype(np.int32) + shift) % 180).astype(np.uint8)
        x = cv2.cvtColor(hsv, cv2.COLOR_HSV2RGB)
    return x


def relight(rgb: np.ndarray, rng: np.random.Generator, light: float) -> np.ndarray:
    """An object's pixels (h, w, 3) uint8 under a light from one side: a gain ramp across it,
    1 +- up to `light` at its edges, towards a random direction."""
    x = rgb.astype(np.float32) / 255.0
    # Five draws of Checking's gamma, exposure and colour cast, retired at 0 (where they were the
    # identity): they stay, so the crop pose model's training crops keep their measured stream.
    rng.random(5)
    h, w = rgb.shape[:2]
    a = rng.uniform(0, 2 * np.pi)
    yy, xx = np.mgrid[0:h, 0:w]
    ramp = ((xx - w / 2) * np.cos(a) + (yy - h / 2) * np.sin(a)) / (0.5 * max(h, w))
    shade = 1.0 + rng.uniform(-light, light) * ramp
    out = np.clip(x * shade[..., None].astype(np.float32), 0.0, 1.0)
    return np.round(out * 255).astype(np.uint8)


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
