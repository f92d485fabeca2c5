"""Background photos: loaded (downscaled to what a composite needs) and cropped at random."""

from __future__ import annotations

import cv2
import numpy as np

from drwlc.core.errors import InputError
from drwlc.core.io import read_rgb


def load_backgrounds(files: list, size: int, min_side: int = 1, knob: str = "min_side") -> list[np.ndarray]:
    """Background photos as uint8 RGB, downscaled so their short side is at most 2 x size;
    InputError naming the file if one is unreadable or its short side is under `min_side` (the
    error names `knob`, the setting that asks for it)."""
    out = []
    for f in files:
        img = read_rgb(f)
        short = min(img.shape[:2])
        if short < min_side:
            raise InputError(f"{f}: background image is {img.shape[1]}x{img.shape[0]} px, under {knob}={min_side}")
        if short > 2 * size:
            r = 2 * size / short
            img = cv2.resize(img, (max(1, round(img.shape[1] * r)), max(1, round(img.shape[0] * r))),
                             interpolation=cv2.INTER_AREA)
        out.append(img)
    return out


def background_crop(photo: np.ndarray, size: int, rng: np.random.Generator, scale_min: float) -> np.ndarray:
    """A random square crop of a photo of any size (its side at least `scale_min` of the photo's
    short side, mirrored half of the time), resized to size x size (uint8 RGB)."""
    h, w = photo.shape[:2]
    side = max(1, int(round(min(h, w) * rng.uniform(scale_min, 1.0))))
    y, x = rng.integers(0, h - side + 1), rng.integers(0, w - side + 1)
    crop = photo[y:y + side, x:x + side]
    if rng.random() < 0.5:
        crop = crop[:, ::-1]
    interp = cv2.INTER_AREA if side > size else cv2.INTER_LINEAR
    return cv2.resize(np.ascontiguousarray(crop), (size, size), interpolation=interp)
