"""Labelling the watch set: the paper's morphological boxes (Eqs. 3 and 4), and their audit.

Polarity. The renders are a dark-ish object on a white backdrop, so throughout this
module *foreground is darker than a threshold level*: a pixel is object when its gray
value is strictly below the level. A threshold T is a backdrop level, given either

* ``ratio`` mode: a share of the image's own maximum, level = T x max(img), T in (0, 1];
* ``absolute`` mode: a gray level on the 0..255 scale, level = T, T in (0, 255].

Eq. 3, the occupied region (one box for the whole set): the mean of all N RGB renders,
to gray, Gaussian filter, binary threshold T_occ, bounding rectangle. The paper writes
T_occ = 0.95 x max(Gauss_img). On a white backdrop max(Gauss_img) is the backdrop
(pixels that no view covers stay at 255), so the region is the pixels *darker than 95%
of the backdrop*. A pixel covered by an object of gray g in a fraction f of the views is
darkened by f (255 - g) in the mean, so it is in the region once f (255 - g) > 0.05 x 255:
the region is where the object sits in a sizeable share of views (f > 10% for a mid-gray
object), not the union of every footprint. Keeping the pixels *above* 0.95 x max, as a
literal reading of a binary threshold would on this backdrop, selects the backdrop: the
box would be the whole image and the ratio test of Eq. 4 would pass anything.

Eq. 4, per image: gray, morphological close with the current kernel, binary threshold
T_single (level from the gray image before the close: T_single x max(Gray_img), as the
paper writes it), bounding rectangle temp_region, and

    ratio = area(temp_region ∩ Occ_region) / area(temp_region),

accepted when ratio > T_rect; otherwise the kernel grows by `close_kernel_step` and the
image is tried again, up to `close_kernel_max`. The close (dilate = max filter, then
erode = min filter) on the gray image is the operation that removes *dark* features
that the kernel does not fit into: specks and speck clusters of floater noise narrower
than the kernel vanish, while the object (wider than the kernel) is restored to its
shape by the erosion. It is the same as an open of the inverted image. Thin dark parts
of the object narrower than the kernel (an antenna) are removed too, which is why the
kernel starts small and grows only when the ratio test fails.

Rejection, never a silent box: an image with no pixel below the T_single level is
rejected as "no foreground"; one whose foreground the close removes entirely, or whose
ratio never exceeds T_rect up to the largest kernel, is rejected with the reason. A box
is always the bounding rectangle of at least one pixel inside the image. Rejected images
are left out of the COCO file altogether (an image without an annotation would teach the
detector that the object is absent); they are listed in the rejected list instead.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import cv2
import numpy as np

from drwlc.core.config import knob
from drwlc.core.errors import InputError
from drwlc.geometry.boxes import intersection_area, mask_to_box

MODES = ("ratio", "absolute")
KERNEL_SHAPES = {"rect": cv2.MORPH_RECT, "ellipse": cv2.MORPH_ELLIPSE, "cross": cv2.MORPH_CROSS}
DEFAULT_WHERE = "params.yaml: label_boxes"


def _is_number(v) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)


def _is_int(v) -> bool:
    return isinstance(v, int) and not isinstance(v, bool)


@dataclass(frozen=True)
class LabelConfig:
    """The thresholds and kernels of Eqs. 3 and 4 (the paper's defaults)."""

    T_occ: float = knob(0.95, help="the occupied region: gray below T_occ (ratio: x the image's maximum gray, "
                                   "(0, 1]; absolute: a gray level, (0, 255])")
    T_occ_mode: str = knob("ratio", choices=MODES, help="ratio | absolute")
    T_single: float = knob(0.9, help="the object in one image: as T_occ")
    T_single_mode: str = knob("ratio", choices=MODES, help="ratio | absolute")
    T_rect: float = knob(0.75, help="a box is kept when this share of it lies inside the occupied region, (0, 1)")
    blur_kernel: int = knob(5, help="Eq. 3's Gaussian filter, px, odd (1: none)")
    # 0: OpenCV's sigma for the size, 0.3 ((k - 1) / 2 - 1) + 0.8
    blur_sigma: float = knob(0.0, help="its sigma, px (0: OpenCV's for the kernel size)", fixed=True)
    close_kernel: int = knob(3, help="Eq. 4's first close kernel, px, odd (1: no close)")
    close_kernel_step: int = knob(2, help="growth a retry, px, even (kernels stay odd)", fixed=True)
    close_kernel_max: int = knob(15, help="largest kernel tried before the image is rejected, px")
    close_kernel_shape: str = knob("rect", choices=tuple(KERNEL_SHAPES), help="rect | ellipse | cross", fixed=True)

    def validate(self, where=DEFAULT_WHERE) -> None:
        where = str(where)
        for name in ("T_occ", "T_single"):
            value, mode = getattr(self, name), getattr(self, f"{name}_mode")
            if mode not in MODES:
                raise InputError(f"{where}.{name}_mode={mode!r} must be one of {', '.join(MODES)}")
            hi = 1.0 if mode == "ratio" else 255.0
            if not _is_number(value) or not 0 < value <= hi:
                unit = "a share of the image maximum" if mode == "ratio" else "a gray level"
                raise InputError(f"{where}.{name}={value!r} must be in (0, {hi:g}] ({unit}, "
                                 f"{name}_mode={mode})")
        if not _is_number(self.T_rect) or not 0 < self.T_rect < 1:
            raise InputError(f"{where}.T_rect={self.T_rect!r} must be in (0, 1)")
        for name in ("blur_kernel", "close_kernel", "close_kernel_max"):
            v = getattr(self, name)
            if not _is_int(v) or v < 1 or v % 2 == 0:
                raise InputError(f"{where}.{name}={v!r} must be an odd positive integer (pixels)")
        if self.close_kernel_max < self.close_kernel:
            raise InputError(f"{where}.close_kernel_max={self.close_kernel_max} must be >= "
                             f"close_kernel={self.close_kernel}")
        s = self.close_kernel_step
        if not _is_int(s) or s < 2 or s % 2:
            raise InputError(f"{where}.close_kernel_step={s!r} must be a positive even integer")
        if not _is_number(self.blur_sigma) or self.blur_sigma < 0:
            raise InputError(f"{where}.blur_sigma={self.blur_sigma!r} must be >= 0 (0: from blur_kernel)")
        if self.close_kernel_shape not in KERNEL_SHAPES:
            raise InputError(f"{where}.close_kernel_shape={self.close_kernel_shape!r} must be one of "
                             f"{', '.join(KERNEL_SHAPES)}")

    def kernels(self) -> list[int]:
        return list(range(self.close_kernel, self.close_kernel_max + 1, self.close_kernel_step))


def threshold_level(img: np.ndarray, value: float, mode: str) -> float:
    """The backdrop level of a threshold: value x max(img) (ratio) or value (absolute)."""
    return float(value) * float(img.max()) if mode == "ratio" else float(value)


def to_gray(rgb: np.ndarray) -> np.ndarray:
    """RGB (uint8 or float on the 0..255 scale) to gray with OpenCV's weights."""
    if rgb.dtype not in (np.uint8, np.float32):
        rgb = rgb.astype(np.float32)
    return cv2.cvtColor(rgb, cv2.COLOR_RGB2GRAY)


@dataclass
class OccupiedRegion:
    """Eq. 3's result: the box (None if the mean image has no foreground) and its inputs."""

    box: list[float] | None
    gauss: np.ndarray  # the blurred gray mean image (H, W) float32, 0..255
    level: float


def occupied_region(mean_rgb: np.ndarray, cfg: LabelConfig) -> OccupiedRegion:
    """Eq. 3 on the mean of the renders (H, W, 3) on the 0..255 scale."""
    gray = to_gray(np.asarray(mean_rgb, dtype=np.float32))
    k = cfg.blur_kernel
    gauss = cv2.GaussianBlur(gray, (k, k), cfg.blur_sigma) if k > 1 else gray
    level = threshold_level(gauss, cfg.T_occ, cfg.T_occ_mode)
    return OccupiedRegion(box=mask_to_box(gauss < level), gauss=gauss, level=level)


@dataclass
class ImageLabel:
    """Eq. 4's result for one image."""

    accepted: bool
    box: list[float] | None = None
    kernel: int | None = None  # the close kernel that gave the accepted box
    ratio: float | None = None  # area(box ∩ Occ) / area(box) of the accepted box
    attempts: list[tuple[int, float]] = field(default_factory=list)  # (kernel, ratio) tried
    reason: str = ""


def close_kernel(size: int, shape: str = "rect") -> np.ndarray:
    return cv2.getStructuringElement(KERNEL_SHAPES[shape], (size, size))


def label_image(rgb: np.ndarray, occ_box, cfg: LabelConfig) -> ImageLabel:
    """Eq. 4 for one RGB uint8 render against the occupied region `occ_box` [x, y, w, h]."""
    gray = to_gray(np.asarray(rgb))
    level = threshold_level(gray, cfg.T_single, cfg.T_single_mode)
    if not np.any(gray < level):
        return ImageLabel(False, reason=f"no foreground: no pixel darker than the T_single level {level:.1f}")
    attempts: list[tuple[int, float]] = []
    for k in cfg.kernels():
        closed = cv2.morphologyEx(gray, cv2.MORPH_CLOSE, close_kernel(k, cfg.close_kernel_shape)) if k > 1 else gray
        box = mask_to_box(closed < level)
        if box is None:
            return ImageLabel(False, attempts=attempts,
                              reason=f"foreground removed by close kernel {k}: every dark region is "
                                     f"narrower than the kernel")
        ratio = float(intersection_area(box, occ_box)) / (box[2] * box[3])
        attempts.append((k, ratio))
        if ratio > cfg.T_rect:
            return ImageLabel(True, box=box, kernel=k, ratio=ratio, attempts=attempts)
    best_k, best = max(attempts, key=lambda a: a[1])
    ks = cfg.kernels()
    return ImageLabel(False, attempts=attempts,
                      reason=f"ratio never exceeded T_rect={cfg.T_rect:g} with close kernels "
                             f"{ks[0]}..{ks[-1]} (best {best:.3f} at kernel {best_k})")
