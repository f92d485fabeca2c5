"""The paper's augmentation of NeRF renders: random scale, random shift, random background.

A render comes with its alpha map (float opacity in [0, 1]). The object is cut out
through the alpha map, never by thresholding colours: with the render's background
colour b_r known (white for the rig and the NeRF), the premultiplied foreground is
``fg = rgb - (1 - alpha) * b_r`` and the new image is ``fg' + (1 - alpha') * b`` for
a new colour b, after fg and alpha went through the same geometric warp.

Geometry, in continuous pixel coordinates (pixel i spans [i, i + 1)): the image is
zoomed by s about the centre of the objects' boxes, then shifted by t, so a point u
goes to ``s * u + (1 - s) * c + t``. Labels follow exactly:

* boxes scale by s about c and shift by t, then are clipped to the image; a box
  with less than ``min_visible`` of its area left is dropped;
* gamma becomes gamma / s: zooming in by s looks like a camera s times closer
  (for the small objects of the rig, where the pinhole is nearly affine);
* theta and phi are unchanged.

Last, optionally, a real camera's look (`drwlc.sim.effects.CameraEffects`: exposure,
white balance, blur, sensor noise) goes on the composite, at the output resolution:
NeRF renders come out clean, the images the detector will see do not.

Resampling is separable (a tent filter, widened when shrinking so it does not
alias): two small matrix products (numpy weights, torch products); every random
draw comes from the `numpy.random.Generator` passed in, so one seed fixes the
whole augmentation.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import torch

from drwlc.core.config import knob
from drwlc.sim.effects import CameraEffects


@dataclass(frozen=True)
class AugmentConfig:
    """The `learn.augment` section: the paper's augmentation and a camera's look."""

    enabled: bool = knob(True, help="augment the renders (false: the renders as watched)")
    scale: list = knob([0.75, 1.33], length=2, items=(0.1, 10.0), help="zoom range, log-uniform")
    shift: float = knob(0.25, 0.0, 1.0, help="shift, share of the image")
    background: bool = knob(True, help="random background colour")
    white_prob: float = knob(0.3, 0.0, 1.0, help="chance of keeping the white backdrop")
    min_visible: float = knob(0.5, 0.0, 1.0, help="least share of the object left in the frame")
    render_background: list = knob([1.0, 1.0, 1.0], length=3, items=(0.0, 1.0), fixed=True,
                                   help="the renders' backdrop colour")
    effects: CameraEffects = knob(CameraEffects(exposure_jitter=0.08, white_balance_jitter=0.04,
                                                noise_std=0.008, blur_sigma=0.3),
                                  help="a camera's look on the result, at the output resolution (all 0: none)")

    def validate(self, where) -> None:
        if self.scale[0] > self.scale[1]:
            raise where.error(f".scale={self.scale!r} has min > max")


def resample_matrix(n_out: int, n_in: int, scale: float, offset: float) -> np.ndarray:
    """(n_out, n_in) weights resampling a 1D signal under u_out = scale * u_in + offset.

    Outside the input the signal is zero. A tent kernel of half-width max(1, 1/scale)
    input pixels: bilinear interpolation when enlarging, an anti-aliasing filter when
    shrinking. Rows are normalised over the infinite input line.
    """
    radius = max(1.0, 1.0 / scale)
    pad = int(math.ceil(radius)) + 1
    src = ((np.arange(n_out) + 0.5) - offset) / scale             # source position of each output centre
    j = np.arange(-pad, n_in + pad)
    w = np.clip(1.0 - np.abs(src[:, None] - (j[None, :] + 0.5)) / radius, 0.0, None)
    w /= np.clip(w.sum(1, keepdims=True), 1e-12, None)
    # Outputs whose kernel does not reach the input line get no weight (zero padding).
    far = (src < -pad) | (src > n_in + pad)
    w[far] = 0.0
    return w[:, pad:pad + n_in].astype(np.float32)


def warp(image: np.ndarray, out_hw: tuple[int, int], scale: tuple[float, float],
         offset: tuple[float, float]) -> np.ndarray:
    """Resample (H, W, C) or (H, W) float image under u' = scale * u + offset per axis (x, y)."""
    img = np.asarray(image, dtype=np.float32)
    if tuple(out_hw) == img.shape[:2] and tuple(scale) == (1.0, 1.0) and tuple(offset) == (0.0, 0.0):
        return img.copy()
    # The products run in torch: numpy's threaded BLAS is many times slower on these small
    # matrices when the cores are busy (it spins), torch's CPU kernels are not.
    ry = torch.from_numpy(resample_matrix(out_hw[0], img.shape[0], scale[1], offset[1]))
    rx = torch.from_numpy(resample_matrix(out_hw[1], img.shape[1], scale[0], offset[0]))
    x = torch.from_numpy(np.ascontiguousarray(img))
    if img.ndim == 2:
        return (ry @ x @ rx.T).numpy()
    (h, w), (hin, win, c) = out_hw, img.shape
    rows = (ry @ x.reshape(hin, win * c)).reshape(h, win, c)               # resample y
    cols = rows.transpose(1, 2).reshape(h * c, win) @ rx.T                 # resample x
    return cols.reshape(h, c, w).transpose(1, 2).contiguous().numpy()


def transform_boxes(boxes: np.ndarray, scale: float, offset: tuple[float, float], width: int,
                    height: int, min_visible: float) -> tuple[np.ndarray, np.ndarray]:
    """Map [x, y, w, h] boxes (n, 4) by u' = scale * u + offset, clip to the image.

    Returns the clipped boxes of the kept objects (m, 4) and the kept indices (m,).
    """
    b = np.asarray(boxes, dtype=np.float64).reshape(-1, 4)
    x0 = b[:, 0] * scale + offset[0]
    y0 = b[:, 1] * scale + offset[1]
    x1, y1 = x0 + b[:, 2] * scale, y0 + b[:, 3] * scale
    area = (x1 - x0) * (y1 - y0)
    cx0, cx1 = np.clip(x0, 0, width), np.clip(x1, 0, width)
    cy0, cy1 = np.clip(y0, 0, height), np.clip(y1, 0, height)
    visible = np.clip(cx1 - cx0, 0, None) * np.clip(cy1 - cy0, 0, None)
    keep = np.nonzero((area > 0) & (visible >= min_visible * area) & (visible > 0))[0]
    out = np.stack([cx0, cy0, cx1 - cx0, cy1 - cy0], -1)[keep]
    return out, keep


def composite(fg: np.ndarray, alpha: np.ndarray, background) -> np.ndarray:
    """Premultiplied foreground (H, W, 3) over a background colour through alpha (H, W)."""
    bg = np.asarray(background, dtype=np.float32).reshape(1, 1, 3)
    return np.clip(fg + (1.0 - alpha[..., None]) * bg, 0.0, 1.0)


def premultiply(rgb: np.ndarray, alpha: np.ndarray, render_background) -> np.ndarray:
    """The premultiplied foreground of an image composited on `render_background`."""
    bg = np.asarray(render_background, dtype=np.float32).reshape(1, 1, 3)
    return rgb.astype(np.float32) - (1.0 - alpha[..., None].astype(np.float32)) * bg


def letterbox_transform(height: int, width: int, size: int) -> tuple[float, tuple[float, float]]:
    """Scale and offset (x, y) that fit an image into a size x size square, centred.

    The longer side fills the square; the shorter is padded equally on both sides.
    A point u maps to scale * u + offset.
    """
    r = size / max(height, width)
    return r, ((size - r * width) / 2.0, (size - r * height) / 2.0)


def layers_of(rgb: np.ndarray, alpha: np.ndarray, render_background) -> np.ndarray:
    """(H, W, 4) float32: the premultiplied foreground of a render and its alpha map.

    What `augment_layers` warps; a dataset computes it once per render and caches it,
    as it does not depend on the random draws.
    """
    alpha = np.asarray(alpha, dtype=np.float32)
    return np.concatenate([premultiply(rgb, alpha, render_background), alpha[..., None]], -1)


def augment(rgb: np.ndarray, alpha: np.ndarray, boxes: np.ndarray, poses: np.ndarray,
            rng: np.random.Generator, cfg: AugmentConfig, out_size: int | None = None
            ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Augment one render and its labels, optionally letterboxing it to out_size first.

    rgb (H, W, 3) float in [0, 1], composited on ``cfg.render_background``; alpha (H, W)
    float in [0, 1]; boxes (n, 4) [x, y, w, h] pixels; poses (n, 3) (theta, phi, gamma).
    See `augment_layers`, which this calls on ``layers_of(rgb, alpha)``.
    """
    return augment_layers(layers_of(rgb, alpha, cfg.render_background), boxes, poses, rng, cfg, out_size)


def augment_layers(layers: np.ndarray, boxes: np.ndarray, poses: np.ndarray, rng: np.random.Generator,
                   cfg: AugmentConfig, out_size: int | None = None
                   ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Augment one render given as `layers_of` (H, W, 4), and its labels.

    The letterbox resize (`letterbox_transform`) and the random zoom and shift are one
    warp, so the image is resampled once; the resize leaves gamma alone (same camera),
    the zoom s divides it. With ``cfg.enabled`` false only the resize is applied and
    the render keeps its background.
    Returns (rgb (S, S, 3), alpha (S, S), boxes (m, 4), poses (m, 3), kept indices (m,)),
    S = out_size (or H = W = S when out_size is None and the image is square).
    """
    h, w = layers.shape[:2]
    oh, ow = (h, w) if out_size is None else (out_size, out_size)
    r, pad = (1.0, (0.0, 0.0)) if out_size is None else letterbox_transform(h, w, out_size)
    boxes = np.asarray(boxes, dtype=np.float64).reshape(-1, 4)
    poses = np.asarray(poses, dtype=np.float64).reshape(-1, 3)
    s, t, bg = 1.0, np.zeros(2), np.asarray(cfg.render_background, dtype=np.float64)
    if cfg.enabled:
        lo, hi = cfg.scale
        s = float(math.exp(rng.uniform(math.log(lo), math.log(hi))))
        t = rng.uniform(-cfg.shift, cfg.shift, size=2) * np.array([ow, oh])
        bg = rng.uniform(0.0, 1.0, size=3)
        if not cfg.background or rng.uniform() < cfg.white_prob:
            bg = np.ones(3)
    # Zoom about the centre of the objects' boxes (in letterboxed coordinates).
    if len(boxes):
        c = np.array([(boxes[:, 0].min() + (boxes[:, 0] + boxes[:, 2]).max()) / 2,
                      (boxes[:, 1].min() + (boxes[:, 1] + boxes[:, 3]).max()) / 2]) * r + pad
    else:
        c = np.array([ow / 2.0, oh / 2.0])
    scale = s * r
    offset = s * np.asarray(pad) + (1.0 - s) * c + t
    warped = warp(layers, (oh, ow), (scale, scale), tuple(offset))
    fg, alpha = warped[..., :3], np.clip(warped[..., 3], 0.0, 1.0)
    out = composite(fg, alpha, bg)
    effects = cfg.effects
    if cfg.enabled and effects.active:  # inactive effects draw nothing: the random stream stays as it was
        out = np.clip(effects.apply_float(out, rng), 0.0, 1.0)
    new_boxes, keep = transform_boxes(boxes, scale, tuple(offset), ow, oh, cfg.min_visible)
    new_poses = poses[keep].copy()
    new_poses[:, 2] /= s
    return out, alpha, new_boxes, new_poses, keep
