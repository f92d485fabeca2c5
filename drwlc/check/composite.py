"""Composites for detection fine-tuning: the object cut out of renders, pasted into backgrounds.

The paper cuts out the region inside the box DETR-DR predicts on a render (Rect) and
keeps the object pixels inside it by morphology AND the Rect region: the same gray
threshold and close as label_boxes (`drwlc.labels`) applied within Rect. The render's
alpha is offered as the mask too (`mask: alpha`). Each cut-out is scaled, shifted and
pasted into a background crop; objects may overlap each other and leave the image at
its border. A pasted object's label is the box of its pixels that stay visible in the
composite, so it matches the composite to the pixel.

What a real room does to the object, each with its knob (0: off): the light on the pasted
object (a directional ramp across it, a colour cast, a gamma, over- or under-exposure:
`relight`), a cast shadow on the background under and beside it (`cast_shadow`),
occluders cut from the background photos pasted over part of it (they hide pixels, so the
label shrinks to what stays visible), and look-alike negatives under it (patches of other
photos, blobs in the object's own colours: never labelled). The NeRF bakes the rig's light;
the detector must not learn that the object always looks like that.

Domain randomisation, each with its knob (0: off), so Checking sees far more of the world
than one room generator: procedural backgrounds (`drwlc.sim.textures`: noise at several scales,
stripes, checkers, gradients, polygons, flat colours) mixed with the stage's backgrounds,
turns and colour jitter of every background, the object's boundary feathered, defocused or
motion-blurred, camera noise over the whole composite, occluders cut from procedural
patches as well as from photos, and procedural shapes as negatives. A soft-edged object's
label is the box of the pixels it dominates (quantised alpha > 0.5) that stay visible, so
labels stay exact under every randomisation (tests/test_check_composite.py).
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import cv2
import numpy as np

from drwlc.check.config import CompositeConfig
from drwlc.geometry.boxes import clip_box, mask_to_box
from drwlc.labels.morphology import close_kernel, threshold_level, to_gray
from drwlc.sim.textures import KINDS, polygon_mask, texture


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


@dataclass(frozen=True)
class Blend:
    """How a pasted object's edge meets the background: feather (a soft alpha), defocus
    (object and alpha blurred), motion (both smeared along `angle` deg over 2 x `size` px)."""

    kind: str
    size: float
    angle: float = 0.0

    def kernel(self) -> np.ndarray | None:
        """The motion kernel (a normalised line), None for the Gaussian kinds."""
        if self.kind != "motion":
            return None
        half = max(1, int(round(self.size)))
        k = np.zeros((2 * half + 1, 2 * half + 1), np.float32)
        a = np.deg2rad(self.angle)
        dx, dy = half * np.cos(a), half * np.sin(a)
        ends = [(int(round(half + sign * dx)), int(round(half + sign * dy))) for sign in (-1, 1)]
        cv2.line(k, ends[0], ends[1], 1.0, 1)
        return k / k.sum()

    def pad(self) -> int:
        return int(np.ceil(3 * self.size)) + 1 if self.kind != "motion" else int(round(self.size)) + 1

    def blur(self, x: np.ndarray) -> np.ndarray:
        k = self.kernel()
        if k is None:
            return cv2.GaussianBlur(x, (0, 0), self.size)
        return cv2.filter2D(x, -1, k, borderType=cv2.BORDER_CONSTANT)

    def apply(self, rgb: np.ndarray, mask: np.ndarray) -> tuple[np.ndarray, np.ndarray, int]:
        """Object pixels (h, w, 3) uint8 and mask (h, w) bool -> colour (h', w', 3) float32 and
        alpha (h', w') float32, padded by the returned margin a side so the blur can spread."""
        p = self.pad()
        a = np.pad(mask.astype(np.float32), p)
        c = np.pad(rgb.astype(np.float32), ((p, p), (p, p), (0, 0)))
        alpha = self.blur(a)
        # Premultiplied: where the blur spreads the object past its edge, its own colour goes with it.
        spread = self.blur(c * a[..., None]) / np.maximum(alpha, 1e-6)[..., None]
        if self.kind == "feather":  # only the edge is soft: the object's own pixels stay sharp
            spread = np.where(a[..., None] > 0, c, spread)
        return spread, np.clip(alpha, 0.0, 1.0), p


def draw_blend(rng: np.random.Generator, cfg: CompositeConfig) -> Blend | None:
    """The edge of one pasted object: feathered, defocused or motion-blurred by chance, else hard."""
    for kind, chance in (("feather", cfg.feather), ("defocus", cfg.defocus), ("motion", cfg.motion_blur)):
        if chance and rng.random() < chance:
            lo = 0.5 if kind != "motion" else 1.0
            return Blend(kind, rng.uniform(lo, max(lo, cfg.blur_px)), rng.uniform(0, 180))
    return None


def camera_noise(canvas: np.ndarray, rng: np.random.Generator, strength: float) -> np.ndarray:
    """Sensor noise over the whole image: Gaussian with std in [0, strength] of full scale, part
    of it shared by the channels (luminance grain), the rest per channel (chroma)."""
    std = rng.uniform(0, strength) * 255.0
    luma = rng.uniform(0, 1)
    shape = canvas.shape
    n = luma * rng.standard_normal(shape[:2] + (1,)) + (1 - luma) * rng.standard_normal(shape)
    return np.clip(np.round(canvas.astype(np.float32) + std * n.astype(np.float32)), 0, 255).astype(np.uint8)


def paste(canvas: np.ndarray, cutout: Cutout, scale: float, x: int, y: int, blend: Blend | None = None) -> np.ndarray:
    """Paste a scaled cut-out with its top-left corner at (x, y), in place; may leave the
    canvas at any border. Returns the pasted pixels' mask (H, W) bool on the canvas: with a
    soft `blend`, the pixels the object dominates (alpha quantised to 8 bits above 0.5)."""
    H, W = canvas.shape[:2]
    h, w = cutout.mask.shape
    nh, nw = max(1, int(round(h * scale))), max(1, int(round(w * scale)))
    rgb = cv2.resize(cutout.rgb, (nw, nh), interpolation=cv2.INTER_LINEAR)
    mask = cv2.resize(cutout.mask.astype(np.uint8), (nw, nh), interpolation=cv2.INTER_NEAREST) > 0
    if blend is not None:
        return paste_soft(canvas, *blend.apply(rgb, mask), x, y)
    full = np.zeros((H, W), bool)
    cx0, cy0, cx1, cy1 = max(x, 0), max(y, 0), min(x + nw, W), min(y + nh, H)
    if cx1 <= cx0 or cy1 <= cy0:
        return full
    sub = mask[cy0 - y:cy1 - y, cx0 - x:cx1 - x]
    region = canvas[cy0:cy1, cx0:cx1]
    region[sub] = rgb[cy0 - y:cy1 - y, cx0 - x:cx1 - x][sub]
    full[cy0:cy1, cx0:cx1] = sub
    return full


def paste_soft(canvas: np.ndarray, colour: np.ndarray, alpha: np.ndarray, pad: int, x: int, y: int) -> np.ndarray:
    """Alpha-blend float colour (h, w, 3) with alpha (h, w) whose unpadded corner goes at (x, y)."""
    H, W = canvas.shape[:2]
    x, y = x - pad, y - pad
    h, w = alpha.shape
    full = np.zeros((H, W), bool)
    cx0, cy0, cx1, cy1 = max(x, 0), max(y, 0), min(x + w, W), min(y + h, H)
    if cx1 <= cx0 or cy1 <= cy0:
        return full
    # 8-bit alpha, so "the object dominates the pixel" (alpha > 0.5) is what the pixels show.
    a = np.round(alpha[cy0 - y:cy1 - y, cx0 - x:cx1 - x] * 255.0)[..., None] / 255.0
    region = canvas[cy0:cy1, cx0:cx1].astype(np.float32)
    mixed = a * np.clip(colour[cy0 - y:cy1 - y, cx0 - x:cx1 - x], 0, 255) + (1.0 - a) * region
    canvas[cy0:cy1, cx0:cx1] = np.clip(np.round(mixed), 0, 255).astype(np.uint8)
    full[cy0:cy1, cx0:cx1] = a[..., 0] > 0.5
    return full


def relight(cut: Cutout, rng: np.random.Generator, cfg: CompositeConfig) -> Cutout:
    """The cut-out under other light: exposure, colour cast, gamma and a directional ramp (a
    light from one side), drawn from `cfg`; the mask is unchanged."""
    if not (cfg.light or cfg.colour_cast or cfg.gamma or cfg.exposure):
        return cut
    x = cut.rgb.astype(np.float32) / 255.0
    g = float(np.exp(rng.uniform(-np.log1p(cfg.gamma), np.log1p(cfg.gamma))))
    gain = rng.uniform(1 - cfg.exposure, 1 + cfg.exposure) * rng.uniform(1 - cfg.colour_cast, 1 + cfg.colour_cast, 3)
    h, w = cut.mask.shape
    a = rng.uniform(0, 2 * np.pi)
    yy, xx = np.mgrid[0:h, 0:w]
    ramp = ((xx - w / 2) * np.cos(a) + (yy - h / 2) * np.sin(a)) / (0.5 * max(h, w))
    shade = 1.0 + rng.uniform(-cfg.light, cfg.light) * ramp
    out = np.clip(x ** g * gain.astype(np.float32) * shade[..., None].astype(np.float32), 0.0, 1.0)
    return replace(cut, rgb=np.round(out * 255).astype(np.uint8))


def scaled_mask(mask: np.ndarray, scale: float) -> np.ndarray:
    h, w = mask.shape
    nh, nw = max(1, int(round(h * scale))), max(1, int(round(w * scale)))
    return cv2.resize(mask.astype(np.uint8), (nw, nh), interpolation=cv2.INTER_NEAREST) > 0


def cast_shadow(canvas: np.ndarray, mask: np.ndarray, x: int, y: int, rng: np.random.Generator) -> None:
    """Darken the canvas (in place) under and beside an object about to be pasted with its
    top-left corner at (x, y): its silhouette squashed, shifted away from a light somewhere
    above, blurred."""
    H, W = canvas.shape[:2]
    h, w = mask.shape
    squash = rng.uniform(0.3, 1.0)
    sh = max(1, int(round(h * squash)))
    shadow = cv2.resize(mask.astype(np.float32), (w, sh), interpolation=cv2.INTER_LINEAR)
    dx, dy = rng.uniform(-0.4, 0.4) * w, rng.uniform(0.1, 0.5) * h
    layer = np.zeros((H, W), np.float32)
    x0, y0 = int(round(x + dx)), int(round(y + h - sh + dy))
    cx0, cy0, cx1, cy1 = max(x0, 0), max(y0, 0), min(x0 + w, W), min(y0 + sh, H)
    if cx1 <= cx0 or cy1 <= cy0:
        return
    layer[cy0:cy1, cx0:cx1] = shadow[cy0 - y0:cy1 - y0, cx0 - x0:cx1 - x0]
    layer = cv2.GaussianBlur(layer, (0, 0), max(1.0, 0.08 * max(h, w)))
    dark = 1.0 - rng.uniform(0.3, 0.7) * np.clip(layer, 0, 1)
    canvas[:] = np.round(canvas.astype(np.float32) * dark[..., None]).astype(np.uint8)


def blob_mask(h: int, w: int, rng: np.random.Generator) -> np.ndarray:
    """A random ellipse or rectangle filling an (h, w) patch."""
    if rng.random() < 0.5:
        return np.ones((h, w), bool)
    yy, xx = np.mgrid[0:h, 0:w]
    return ((xx + 0.5 - w / 2) / (w / 2)) ** 2 + ((yy + 0.5 - h / 2) / (h / 2)) ** 2 <= 1.0


def patch_from(photos, size: int, h: int, w: int, rng: np.random.Generator, fallback: np.ndarray) -> np.ndarray:
    """An (h, w) patch of a random background photo (or of `fallback`), uint8 RGB."""
    src = photos[int(rng.integers(len(photos)))] if photos else fallback
    sh, sw = src.shape[:2]
    if sh < h or sw < w:
        src = cv2.resize(src, (max(w, sw), max(h, sh)), interpolation=cv2.INTER_LINEAR)
        sh, sw = src.shape[:2]
    y, x = int(rng.integers(0, sh - h + 1)), int(rng.integers(0, sw - w + 1))
    return src[y:y + h, x:x + w]


def paste_patch(canvas: np.ndarray, rgb: np.ndarray, mask: np.ndarray, x: int, y: int) -> np.ndarray:
    """Paste masked pixels with their top-left corner at (x, y), in place; their canvas mask."""
    return paste(canvas, Cutout(rgb=np.ascontiguousarray(rgb), mask=mask), 1.0, x, y)


def add_distractors(canvas: np.ndarray, cutouts: list[Cutout], photos, rng: np.random.Generator) -> None:
    """One or two look-alike negatives: a patch of another photo, or a blob in one of the
    object's own colours (with a little texture), anywhere in the canvas (in place)."""
    size = canvas.shape[0]
    for _ in range(int(rng.integers(1, 3))):
        h, w = (int(rng.integers(max(4, size // 10), max(5, size // 3))) for _ in range(2))
        mask = blob_mask(h, w, rng)
        if cutouts and rng.random() < 0.5:
            cut = cutouts[int(rng.integers(len(cutouts)))]
            colour = cut.rgb[cut.mask][int(rng.integers(int(cut.mask.sum())))].astype(np.float32)
            noise = rng.normal(0, 12, (h, w, 3))
            rgb = np.clip(colour + noise, 0, 255).astype(np.uint8)
        else:
            rgb = patch_from(photos, size, h, w, rng, canvas)
        paste_patch(canvas, rgb, mask, int(rng.integers(-w // 2, size - w // 2)),
                    int(rng.integers(-h // 2, size - h // 2)))


def shape_patch(h: int, w: int, rng: np.random.Generator, kinds=KINDS) -> tuple[np.ndarray, np.ndarray]:
    """A procedural patch: a random polygon or ellipse filling (h, w), textured or one colour."""
    mask = polygon_mask(h, w, rng, centre=(w / 2, h / 2), radius=max(h, w) / 2)
    if not mask.any():
        mask = blob_mask(h, w, rng)
    return texture(h, w, rng, kinds if rng.random() < 0.7 else ("colour",)), mask


def add_shapes(canvas: np.ndarray, rng: np.random.Generator, kinds=KINDS) -> None:
    """One to four procedural shapes (random polygons, textured or in random colours) anywhere
    in the canvas (in place): negatives that are never labelled."""
    size = canvas.shape[0]
    for _ in range(int(rng.integers(1, 5))):
        h, w = (int(rng.integers(max(4, size // 10), max(5, size // 2))) for _ in range(2))
        rgb, mask = shape_patch(h, w, rng, kinds)
        x, y = int(rng.integers(-w // 2, size - w // 2)), int(rng.integers(-h // 2, size - h // 2))
        paste_patch(canvas, rgb, mask, x, y)


def add_occluder(canvas: np.ndarray, box, photos, rng: np.random.Generator, cfg: CompositeConfig | None = None
                 ) -> np.ndarray:
    """A patch over part of an object's box [x0, y0, x1, y1] (in place): of a background photo,
    or (chance `cfg.occluder_texture`) a procedural shape; its mask."""
    x0, y0, x1, y1 = box
    bw, bh = max(2, x1 - x0), max(2, y1 - y0)
    w, h = max(2, int(bw * rng.uniform(0.25, 0.6))), max(2, int(bh * rng.uniform(0.25, 0.6)))
    cx, cy = rng.uniform(x0, x1), rng.uniform(y0, y1)
    if cfg is not None and cfg.occluder_texture and rng.random() < cfg.occluder_texture:
        rgb, mask = shape_patch(h, w, rng, cfg.textures)
    else:
        rgb = patch_from(photos, canvas.shape[0], h, w, rng, canvas)
        mask = blob_mask(h, w, rng)
    return paste_patch(canvas, rgb, mask, int(round(cx - w / 2)), int(round(cy - h / 2)))


def compose(background: np.ndarray, cutouts: list[Cutout], rng: np.random.Generator,
            cfg: CompositeConfig, placed: list | None = None, photos=None,
            visible: list | None = None) -> tuple[np.ndarray, list[list[float]]]:
    """Paste cut-outs into a background (S, S, 3) uint8 -> (composite, boxes [x, y, w, h]).

    Later objects may cover earlier ones, and occluders cover them all; each label is the box
    of the object's pixels still visible at the end, and objects left with too little of
    themselves are dropped. ``placed``, when given, receives (cutout index, paste scale) of
    each box, in order; ``visible`` the (S, S) bool mask each box is the box of. `photos`
    (background images) supply occluders and negatives.
    """
    canvas = background.copy()
    size = canvas.shape[0]
    if cfg.shapes and rng.random() < cfg.shapes:
        add_shapes(canvas, rng, cfg.textures)
    if cfg.distractors and rng.random() < cfg.distractors:
        add_distractors(canvas, cutouts, photos, rng)
    masks = []
    for cut in cutouts:
        scale = float(np.exp(rng.uniform(np.log(cfg.scale[0]), np.log(cfg.scale[1]))))
        h, w = (max(1, int(round(s * scale))) for s in cut.mask.shape)
        # Anywhere with at most `border` of the object outside the canvas: border crops happen.
        out_w, out_h = int(round(cfg.border * w)), int(round(cfg.border * h))
        x = int(rng.integers(-out_w, size - w + out_w + 1))
        y = int(rng.integers(-out_h, size - h + out_h + 1))
        cut = relight(cut, rng, cfg)
        if cfg.shadow and rng.random() < cfg.shadow:
            cast_shadow(canvas, scaled_mask(cut.mask, scale), x, y, rng)
        blend = draw_blend(rng, cfg)
        masks.append((paste(canvas, cut, scale, x, y, blend), cut.mask.sum() * scale * scale, scale,
                      (x, y, x + w, y + h)))
    covered = np.zeros(canvas.shape[:2], bool)
    if cfg.occluder:
        for *_, box in masks:
            if rng.random() < cfg.occluder:
                covered |= add_occluder(canvas, box, photos, rng, cfg)
    boxes, kept, shown = [], [], []
    for index in reversed(range(len(masks))):
        mask, full_area, scale, _ = masks[index]
        seen = mask & ~covered
        covered |= mask
        if seen.sum() >= max(cfg.min_pixels, cfg.min_visible * full_area):
            boxes.append(mask_to_box(seen))
            kept.append((index, scale))
            shown.append(seen)
    if cfg.noise:
        canvas = camera_noise(canvas, rng, cfg.noise)
    if placed is not None:
        placed.extend(kept[::-1])
    if visible is not None:
        visible.extend(shown[::-1])
    return canvas, boxes[::-1]
