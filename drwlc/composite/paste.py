"""Pasting a cut-out: an object's pixels and mask, scaled, placed anywhere on a canvas (also
partly off it), with the mask of the pixels it covers there, so a label can match the pixels."""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np


@dataclass
class Cutout:
    """An object cut out of a render: pixels (h, w, 3) uint8 and its mask (h, w) bool."""

    rgb: np.ndarray
    mask: np.ndarray


def paste(canvas: np.ndarray, cutout: Cutout, scale: float, x: int, y: int) -> np.ndarray:
    """Paste a scaled cut-out with its top-left corner at (x, y), in place; may leave the
    canvas at any border. Returns the pasted pixels' mask (H, W) bool on the canvas."""
    H, W = canvas.shape[:2]
    h, w = cutout.mask.shape
    nh, nw = max(1, int(round(h * scale))), max(1, int(round(w * scale)))
    rgb = cv2.resize(cutout.rgb, (nw, nh), interpolation=cv2.INTER_LINEAR)
    mask = cv2.resize(cutout.mask.astype(np.uint8), (nw, nh), interpolation=cv2.INTER_NEAREST) > 0
    full = np.zeros((H, W), bool)
    cx0, cy0, cx1, cy1 = max(x, 0), max(y, 0), min(x + nw, W), min(y + nh, H)
    if cx1 <= cx0 or cy1 <= cy0:
        return full
    sub = mask[cy0 - y:cy1 - y, cx0 - x:cx1 - x]
    region = canvas[cy0:cy1, cx0:cx1]
    region[sub] = rgb[cy0 - y:cy1 - y, cx0 - x:cx1 - x][sub]
    full[cy0:cy1, cx0:cx1] = sub
    return full
