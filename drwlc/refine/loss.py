"""What refinement minimises: the crop against the NerfTree's render at a pose, robustly.

The render gives, a pixel, the object's premultiplied colour C (3,) and opacity A. The image
is modelled as ``M = g * C + b * A + (1 - A) * B``: the object under a per-channel affine
colour change (gain g, offset b: the room's light and the camera's look, fitted in closed form
at each pose) over a background colour B, the median of the ring of crop pixels outside the
detection box that the render leaves free. B comes from that ring only: a background filled
in from every free pixel would copy the object itself wherever the render misses it, and
explain it away. The terms:

* colour: I - M at every crop pixel;
* gradient: the horizontal and vertical differences of I - M, where the offset and smooth
  light cancel and edges and texture remain.

Each term's residuals go through a Huber M-estimator at the scale ``huber``.

Image and model are compared blurred (a Gaussian of `blur` grid cells, coarse to fine over the
levels): a render's silhouette is sharp, so unblurred its Jacobian is a few huge values at the
edges and Gauss-Newton takes tiny steps; blurred, the basin widens and the steps are the ones
the loss needs. Residuals are M-estimator-weighted (iteratively reweighted least squares) and
each term is a mean over its residuals, so the weights of params.yaml mean the same at any crop
size. The colour model is fitted at the current pose and held fixed while a step is judged, so
costs compare like with like. The score (``score``) is the normalised cross-correlation of the
crop with M (ncc: how well the render at this pose explains the image, 1 at a perfect match) or
`drwlc.refine.robust.robust_score` (robust: region and edge agreement, which light, shadows and
occluders move less).
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from drwlc.refine.robust import m_cost, m_weights, robust_score


@dataclass
class ColourModel:
    """The pose-dependent parts of the image model, fitted at one render."""

    gain: np.ndarray        # (3,)
    offset: np.ndarray      # (3,)
    background: np.ndarray  # (N, 3)
    trust: np.ndarray       # (N,) how near the background estimate is to background actually seen


@dataclass
class Evaluation:
    """One pose's render, model, residual cost and Gauss-Newton system."""

    rgb: np.ndarray
    alpha: np.ndarray
    model: ColourModel
    cost: float
    hessian: np.ndarray     # (6, 6)
    gradient: np.ndarray    # (6,)
    score: float            # the one `cfg.score` names
    scores: dict | None = None  # every kind's: {"ncc": ..., "robust": ...}


def fit_colour_model(image: np.ndarray, rgb: np.ndarray, alpha: np.ndarray, ring: np.ndarray, shape) -> ColourModel:
    """Fit gain, offset and background to the crop (N pixels; `ring` (N,) bool)."""
    free = ring & (alpha < 0.05)
    if free.sum() < 4:  # the render covers the ring: any free pixel stands in
        free = alpha < 0.05
    background = fill_background(image, free, shape)
    gain, offset = fit_affine(image - (1.0 - alpha)[:, None] * background, rgb, alpha)
    gh, gw = shape
    near = cv2.GaussianBlur(free.astype(np.float64).reshape(gh, gw), (0, 0), max(1.0, 0.05 * max(gh, gw)))
    trust = np.clip(near.reshape(-1) / max(float(near.max()), 1e-6), 0.0, 1.0)
    return ColourModel(gain, offset, background, trust)


def fill_background(image: np.ndarray, free: np.ndarray, shape) -> np.ndarray:
    """The background (N, 3): the image where `free`, and inside the detection box a smooth fill
    from the free pixels around it (normalised convolution), so a patterned floor is followed
    near the object's edges where a single colour would not be."""
    gh, gw = shape
    if not free.any():
        return np.ones_like(image)
    sigma = max(1.0, 0.12 * max(gh, gw))
    w = free.astype(np.float64).reshape(gh, gw)
    num = cv2.GaussianBlur((image * w.reshape(-1, 1)).reshape(gh, gw, 3), (0, 0), sigma,
                           borderType=cv2.BORDER_REPLICATE)
    den = cv2.GaussianBlur(w, (0, 0), sigma, borderType=cv2.BORDER_REPLICATE)
    mean = image[free].mean(0)
    fill = np.where((den > 1e-3)[..., None], num / np.maximum(den, 1e-3)[..., None], mean).reshape(-1, 3)
    return np.where(free[:, None], image, fill)


def fit_affine(target: np.ndarray, rgb: np.ndarray, alpha: np.ndarray, ridge: float = 1e-3):
    """Per channel, gain and offset minimising sum A (target - g C - b A)^2 over the pixels; a
    little ridge toward g = 1, b = 0 keeps a flat or tiny object from a degenerate fit."""
    w = alpha
    n = max(float(w.sum()), 1e-6)
    # The three channels' 2 x 2 normal equations at once (closed form, Cramer's rule).
    a11 = w @ (rgb * rgb) + ridge * n
    a12 = (w * alpha) @ rgb
    a22 = float(w @ (alpha * alpha)) + ridge * n
    b1 = w @ (rgb * target) + ridge * n
    b2 = (w * alpha) @ target
    det = a11 * a22 - a12 * a12
    gain = (b1 * a22 - a12 * b2) / det
    offset = (a11 * b2 - a12 * b1) / det
    return np.clip(gain, 0.2, 5.0), np.clip(offset, -1.0, 1.0)


def blur(field: np.ndarray, shape, sigma: float) -> np.ndarray:
    """A per-pixel field (N, ...) blurred on the (gh, gw) grid by a Gaussian of `sigma` cells."""
    if sigma <= 0:
        return field
    gh, gw = shape
    flat = field.reshape(gh, gw, -1).astype(np.float64)
    parts = [cv2.GaussianBlur(flat[..., i:i + 256], (0, 0), sigma, borderType=cv2.BORDER_REPLICATE)
             for i in range(0, flat.shape[-1], 256)]
    out = np.concatenate([q.reshape(gh, gw, -1) for q in parts], -1)
    return out.reshape(field.shape)


def _differences(field: np.ndarray, shape) -> np.ndarray:
    """Horizontal and vertical neighbour differences of a per-pixel field (N, ...) on the grid."""
    gh, gw = shape
    f = field.reshape(gh, gw, *field.shape[1:])
    return np.concatenate([(f[:, 1:] - f[:, :-1]).reshape(-1, *field.shape[1:]),
                           (f[1:] - f[:-1]).reshape(-1, *field.shape[1:])])


def terms(image, rgb, alpha, j_rgb, j_alpha, model: ColourModel, shape, sigma: float, cfg):
    """[(weight, residuals (M,), their Jacobian (M, 6) or None)] of the two terms, and the
    modelled image (N, 3); `image` comes blurred by `sigma` already."""
    g, b, bg = model.gain, model.offset, model.background
    pred = g * rgb + b * alpha[:, None] + (1.0 - alpha)[:, None] * bg
    r_colour = image - blur(pred, shape, sigma)               # (N, 3)
    out = []
    j_colour = None
    if j_rgb is not None:
        j_colour = -blur(np.broadcast_to(g, rgb.shape)[:, :, None] * j_rgb + (b - bg)[:, :, None] * j_alpha[:, None, :],
                         shape, sigma)
    if cfg.w_colour:
        # A pixel counts as far as the model can say what it shows: the object where the render
        # has it, the background near where background is seen (`trust`); elsewhere the fill
        # behind the object is a guess.
        w = np.sqrt(np.clip(blur(alpha, shape, sigma) + model.trust, 0.0, 1.0))[:, None]
        out.append((cfg.w_colour, (w * r_colour).reshape(-1),
                    None if j_colour is None else (w[:, :, None] * j_colour).reshape(-1, 6)))
    if cfg.w_gradient:
        r_grad = _differences(r_colour, shape)
        j_grad = None if j_colour is None else _differences(j_colour, shape).reshape(-1, 6)
        out.append((cfg.w_gradient, r_grad.reshape(-1), j_grad))
    return out, pred


def evaluate(image, blurred, rgb, alpha, j_rgb, j_alpha, shape, ring, sigma, cfg,
             model: ColourModel | None = None) -> Evaluation:
    """The cost, Gauss-Newton system and score of a render of the crop `image` (N, 3) (and the
    crop blurred by `sigma` cells, `blurred`); the colour model is fitted here unless one is
    given (to judge a step with the model of the pose it started from)."""
    model = model or fit_colour_model(image, rgb, alpha, ring, shape)
    parts, pred = terms(blurred, rgb, alpha, j_rgb, j_alpha, model, shape, sigma, cfg)
    cost, h, grad = 0.0, np.zeros((6, 6)), np.zeros(6)
    for weight, r, j in parts:
        if r.size == 0:
            continue
        cost += weight * m_cost(r, cfg.huber)
        if j is not None:
            w = weight * m_weights(r, cfg.huber) / r.size
            h += (j * w[:, None]).T @ j
            grad += j.T @ (w * r)
    scores = {"ncc": score(image, pred),
              "robust": robust_score(image, model.gain * rgb + model.offset * alpha[:, None], alpha, ring, shape,
                                     cfg.score_edge_share)}
    return Evaluation(rgb, alpha, model, cost, h, grad, scores[cfg.score], scores)


def score(image: np.ndarray, pred: np.ndarray) -> float:
    """Normalised cross-correlation of the crop and the modelled image (all channels)."""
    a, b = image.reshape(-1) - image.mean(), pred.reshape(-1) - pred.mean()
    den = float(np.sqrt((a * a).sum() * (b * b).sum()))
    return float((a * b).sum() / den) if den > 1e-12 else 0.0
