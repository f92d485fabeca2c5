"""Composites for detection fine-tuning: the object cut out of renders, pasted into backgrounds.

The paper cuts out the region inside the box DETR-DR predicts on a render (Rect) and
keeps the object pixels inside it by morphology AND the Rect region: the same gray
threshold and close as label_boxes (`drwlc.labels`) applied within Rect. The render's
alpha is offered as the mask too (`mask: alpha`). Each cut-out is scaled, shifted and
pasted into a background crop; objects may overlap each other and leave the image at
its border. A pasted object's label is the box of its pixels that stay visible in the
composite, so it matches the composite to the pixel.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from drwlc.boxes import clip_box, mask_to_box
from drwlc.config import knob
from drwlc.labels import close_kernel, threshold_level, to_gray

MASK_METHODS = ("morphology", "alpha")


@dataclass(frozen=True)
class CompositeConfig:
    """Knobs of the composites (the `check.composite` section of params.yaml)."""

    mask: str = knob("morphology", choices=MASK_METHODS)  # morphology (the paper's) or alpha (the render's)
    T_single: float = knob(0.9, 1e-6, 1.0)  # morphology: object = closed gray below T_single x max(gray)
    close_kernel: int = knob(3, 1, 99)      # odd
    objects: list = knob([1, 3], length=2, items=(1, 100))   # pasted objects a composite, [min, max]
    scale: list = knob([0.6, 1.4], length=2, items=(1e-3, 100.0))  # pasted size relative to the render
    min_visible: float = knob(0.3, 0.0, 1.0)  # least share of a pasted object left visible to keep its label
    min_pixels: int = knob(12, 0, None)
    background_scale_min: float = knob(0.4, 1e-3, 1.0)  # background crop side relative to the photo's short side
    camera_effects: bool = knob(True)  # learn.augment.effects on each composite: the pasted render is clean

    def validate(self, where) -> None:
        if self.close_kernel % 2 == 0:
            raise where.error(f".close_kernel={self.close_kernel!r} must be odd")
        if self.objects[0] > self.objects[1] or not all(isinstance(v, int) for v in self.objects):
            raise where.error(f".objects={self.objects!r} must be integers [min, max] with min <= max")
        if self.scale[0] > self.scale[1]:
            raise where.error(f".scale={self.scale!r} has min > max")


@dataclass
class Cutout:
    """An object cut out of a render: pixels (h, w, 3) uint8 and its mask (h, w) bool."""

    rgb: np.ndarray
    mask: np.ndarray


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


def compose(background: np.ndarray, cutouts: list[Cutout], rng: np.random.Generator,
            cfg: CompositeConfig, placed: list | None = None) -> tuple[np.ndarray, list[list[float]]]:
    """Paste cut-outs into a background (S, S, 3) uint8 -> (composite, boxes [x, y, w, h]).

    Later objects may cover earlier ones; each label is the box of the object's pixels
    still visible at the end, and objects left with too little of themselves are dropped.
    ``placed``, when given, receives (cutout index, paste scale) of each box, in order.
    """
    canvas = background.copy()
    size = canvas.shape[0]
    masks = []
    for cut in cutouts:
        scale = rng.uniform(cfg.scale[0], cfg.scale[1])
        h, w = (max(1, int(round(s * scale))) for s in cut.mask.shape)
        # Anywhere with at least a third of the object inside the canvas: border crops happen.
        x = int(rng.integers(-w // 3, size - (2 * w) // 3 + 1))
        y = int(rng.integers(-h // 3, size - (2 * h) // 3 + 1))
        masks.append((paste(canvas, cut, scale, x, y), cut.mask.sum() * scale * scale, scale))
    boxes, kept = [], []
    covered = np.zeros(canvas.shape[:2], bool)
    for index in reversed(range(len(masks))):
        mask, full_area, scale = masks[index]
        visible = mask & ~covered
        covered |= mask
        if visible.sum() >= max(cfg.min_pixels, cfg.min_visible * full_area):
            boxes.append(mask_to_box(visible))
            kept.append((index, scale))
    if placed is not None:
        placed.extend(kept[::-1])
    return canvas, boxes[::-1]
