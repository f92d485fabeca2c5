"""Checking's composites: the object cut out of renders, pasted into background crops.

The paper cuts out the region inside the box DETR-DR predicts on a render (Rect) and
keeps the object pixels inside it by morphology AND the Rect region: the same gray
threshold and close as label_boxes (`drwlc.labels`) applied within Rect. The render's
alpha is offered as the mask too (`mask: alpha`). Each cut-out is scaled, shifted and
pasted (`drwlc.composite.paste`) into a random crop of a background photo; objects may
overlap each other and leave the image at its border. A pasted object's label is the box
of its pixels that stay visible in the composite, so it matches the composite to the pixel.
"""

from __future__ import annotations

import cv2
import numpy as np

from drwlc.check.config import CompositeConfig
from drwlc.composite.backgrounds import background_crop
from drwlc.composite.paste import Cutout, paste
from drwlc.geometry.boxes import clip_box, mask_to_box
from drwlc.labels.morphology import close_kernel, threshold_level, to_gray


def integer_rect(box, width: int, height: int) -> tuple[int, int, int, int] | None:
    """[x, y, w, h] to whole pixels (x0, y0, x1, y1) covering it, clipped to the image."""
    clipped = clip_box(box, width, height)
    if clipped is None:
        return None
    x, y, w, h = clipped
    x0, y0 = int(np.floor(x)), int(np.floor(y))
    x1, y1 = int(np.ceil(x + w)), int(np.ceil(y + h))
    return (x0, y0, x1, y1) if x1 > x0 and y1 > y0 else None


def cut_out(render_rgb: np.ndarray, rect_box, cfg: CompositeConfig,
            alpha: np.ndarray | None = None) -> Cutout | None:
    """The object inside Rect: morphology AND Rect (the paper), or alpha > 0.5 AND Rect."""
    h, w = render_rgb.shape[:2]
    rect = integer_rect(rect_box, w, h)
    if rect is None:
        return None
    x0, y0, x1, y1 = rect
    crop = render_rgb[y0:y1, x0:x1]
    if cfg.mask == "alpha":
        if alpha is None:
            raise ValueError("mask 'alpha' needs the render's alpha map")
        mask = alpha[y0:y1, x0:x1] > 0.5
    else:
        gray_full = to_gray(render_rgb)
        level = threshold_level(gray_full, cfg.T_single, "ratio")  # the backdrop sets the level
        gray = gray_full[y0:y1, x0:x1]
        if cfg.close_kernel > 1:
            gray = cv2.morphologyEx(gray, cv2.MORPH_CLOSE, close_kernel(cfg.close_kernel))
        mask = gray < level
    if mask.sum() < cfg.min_pixels:
        return None
    return Cutout(rgb=np.ascontiguousarray(crop), mask=mask)


def draw_background(photos: list[np.ndarray], size: int, rng: np.random.Generator, scale_min: float) -> np.ndarray:
    """A composite's (size, size, 3) background: a random crop of a random photo."""
    return background_crop(photos[int(rng.integers(len(photos)))], size, rng, scale_min)


def compose(background: np.ndarray, cutouts: list[Cutout], rng: np.random.Generator,
            cfg: CompositeConfig, placed: list | None = None,
            visible: list | None = None) -> tuple[np.ndarray, list[list[float]]]:
    """Paste cut-outs into a background (S, S, 3) uint8 -> (composite, boxes [x, y, w, h]).

    Later objects may cover earlier ones; each label is the box of the object's pixels still
    visible at the end, and objects left with too little of themselves are dropped. ``placed``,
    when given, receives (cutout index, paste scale) of each box, in order; ``visible`` the
    (S, S) bool mask each box is the box of.
    """
    canvas = background.copy()
    size = canvas.shape[0]
    masks = []
    for cut in cutouts:
        scale = float(np.exp(rng.uniform(np.log(cfg.scale[0]), np.log(cfg.scale[1]))))
        h, w = (max(1, int(round(s * scale))) for s in cut.mask.shape)
        # Anywhere with at most `border` of the object outside the canvas: border crops happen.
        out_w, out_h = int(round(cfg.border * w)), int(round(cfg.border * h))
        x = int(rng.integers(-out_w, size - w + out_w + 1))
        y = int(rng.integers(-out_h, size - h + out_h + 1))
        masks.append((paste(canvas, cut, scale, x, y), cut.mask.sum() * scale * scale, scale))
    covered = np.zeros(canvas.shape[:2], bool)
    boxes, kept, shown = [], [], []
    for index in reversed(range(len(masks))):
        mask, full_area, scale = masks[index]
        seen = mask & ~covered
        covered |= mask
        if seen.sum() >= max(cfg.min_pixels, cfg.min_visible * full_area):
            boxes.append(mask_to_box(seen))
            kept.append((index, scale))
            shown.append(seen)
    if placed is not None:
        placed.extend(kept[::-1])
    if visible is not None:
        visible.extend(shown[::-1])
    return canvas, boxes[::-1]
