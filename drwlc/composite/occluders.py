"""Occluders: blobs over part of an object, filled from a background photo or a texture."""

from __future__ import annotations

import cv2
import numpy as np


def blob_mask(h: int, w: int, rng: np.random.Generator) -> np.ndarray:
    """A random ellipse or rectangle filling an (h, w) patch."""
    if rng.random() < 0.5:
        return np.ones((h, w), bool)
    yy, xx = np.mgrid[0:h, 0:w]
    return ((xx + 0.5 - w / 2) / (w / 2)) ** 2 + ((yy + 0.5 - h / 2) / (h / 2)) ** 2 <= 1.0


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


def patch_from(photos, h: int, w: int, rng: np.random.Generator, fallback: np.ndarray) -> np.ndarray:
    """An (h, w) patch of a random background photo (or of `fallback`), uint8 RGB."""
    src = photos[int(rng.integers(len(photos)))] if photos else fallback
    sh, sw = src.shape[:2]
    if sh < h or sw < w:
        src = cv2.resize(src, (max(w, sw), max(h, sh)), interpolation=cv2.INTER_LINEAR)
        sh, sw = src.shape[:2]
    y, x = int(rng.integers(0, sh - h + 1)), int(rng.integers(0, sw - w + 1))
    return src[y:y + h, x:x + w]
