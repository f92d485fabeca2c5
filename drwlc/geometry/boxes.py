"""Boxes in pixel space: [x, y, w, h] as COCO, from masks, and their overlaps.

DETR-DR's normalised (cx, cy, w, h) boxes and their torch ops live in
`drwlc.detr.box_ops`; this module is the pixel-space, numpy side used by data and labels.
"""

from __future__ import annotations

import numpy as np


def mask_to_box(mask: np.ndarray) -> list[float] | None:
    """Tight [x, y, w, h] around the True pixels (pixel edges), or None if empty."""
    ys, xs = np.nonzero(mask)
    if xs.size == 0:
        return None
    x0, y0, x1, y1 = xs.min(), ys.min(), xs.max() + 1, ys.max() + 1
    return [float(x0), float(y0), float(x1 - x0), float(y1 - y0)]


def xywh_to_xyxy(box) -> np.ndarray:
    b = np.asarray(box, dtype=np.float64)
    return np.concatenate([b[..., :2], b[..., :2] + b[..., 2:4]], -1)


def xyxy_to_xywh(box) -> np.ndarray:
    b = np.asarray(box, dtype=np.float64)
    return np.concatenate([b[..., :2], b[..., 2:4] - b[..., :2]], -1)


def intersection_area(a, b) -> np.ndarray:
    """Intersection area of [x, y, w, h] boxes, broadcast over leading axes."""
    a, b = xywh_to_xyxy(a), xywh_to_xyxy(b)
    w = np.clip(np.minimum(a[..., 2], b[..., 2]) - np.maximum(a[..., 0], b[..., 0]), 0, None)
    h = np.clip(np.minimum(a[..., 3], b[..., 3]) - np.maximum(a[..., 1], b[..., 1]), 0, None)
    return w * h


def box_iou(a, b) -> np.ndarray:
    """IoU of [x, y, w, h] boxes, broadcast over leading axes (0 where both are empty)."""
    a, b = np.asarray(a, dtype=np.float64), np.asarray(b, dtype=np.float64)
    inter = intersection_area(a, b)
    union = a[..., 2] * a[..., 3] + b[..., 2] * b[..., 3] - inter
    return np.where(union > 0, inter / np.where(union > 0, union, 1), 0.0)


def clip_box(box, width: int, height: int) -> list[float] | None:
    """Clip [x, y, w, h] to the image; None if nothing is left."""
    x0, y0, x1, y1 = xywh_to_xyxy(box)
    x0, x1 = np.clip([x0, x1], 0, width)
    y0, y1 = np.clip([y0, y1], 0, height)
    if x1 <= x0 or y1 <= y0:
        return None
    return [float(x0), float(y0), float(x1 - x0), float(y1 - y0)]
