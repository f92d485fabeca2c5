"""Checking's backgrounds: the stage's photos loaded, cropped, turned and colour-jittered."""

from __future__ import annotations

import cv2
import numpy as np

from drwlc.check.config import CompositeConfig
from drwlc.core.errors import InputError
from drwlc.core.io import read_rgb
from drwlc.sim.textures import colour_jitter, texture


def load_backgrounds(files: list, size: int, min_side: int = 1) -> list[np.ndarray]:
    """Background photos as uint8 RGB, downscaled so their short side is at most 2 x size;
    InputError naming the file if one is unreadable or its short side is under `min_side`."""
    out = []
    for f in files:
        img = read_rgb(f)
        short = min(img.shape[:2])
        if short < min_side:
            raise InputError(f"{f}: background image is {img.shape[1]}x{img.shape[0]} px, under "
                             f"check.composite.min_background_px={min_side}")
        if short > 2 * size:
            r = 2 * size / short
            img = cv2.resize(img, (max(1, round(img.shape[1] * r)), max(1, round(img.shape[0] * r))),
                             interpolation=cv2.INTER_AREA)
        out.append(img)
    return out


def background_crop(photo: np.ndarray, size: int, rng: np.random.Generator, scale_min: float) -> np.ndarray:
    """A random square crop of a photo of any size, resized to size x size (uint8 RGB)."""
    h, w = photo.shape[:2]
    side = max(1, int(round(min(h, w) * rng.uniform(scale_min, 1.0))))
    y, x = rng.integers(0, h - side + 1), rng.integers(0, w - side + 1)
    crop = photo[y:y + side, x:x + side]
    if rng.random() < 0.5:
        crop = crop[:, ::-1]
    interp = cv2.INTER_AREA if side > size else cv2.INTER_LINEAR
    return cv2.resize(np.ascontiguousarray(crop), (size, size), interpolation=interp)


def turn(image: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """Upside down, or a quarter turn either way (square images keep their shape)."""
    k = int(rng.integers(3))
    return np.ascontiguousarray(image[::-1] if k == 0 else np.rot90(image, 1 if k == 1 else 3))


def draw_background(photos: list[np.ndarray], size: int, rng: np.random.Generator, cfg: CompositeConfig) -> np.ndarray:
    """A composite's (size, size, 3) background: a procedural texture (chance `procedural`) or a
    random crop of a random photo, then maybe turned and colour-jittered."""
    if cfg.procedural and rng.random() < cfg.procedural:
        bg = texture(size, size, rng, cfg.textures)
    else:
        bg = background_crop(photos[int(rng.integers(len(photos)))], size, rng, cfg.background_scale_min)
    if cfg.background_turn and rng.random() < cfg.background_turn:
        bg = turn(bg, rng)
    if cfg.background_jitter:
        bg = colour_jitter(bg, rng, rng.uniform(0, cfg.background_jitter))
    return bg
