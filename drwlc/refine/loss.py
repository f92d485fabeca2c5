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
  light cancel and edges and texture remain;
* silhouette: A against the crop's colour segmentation, the posterior that a pixel's colour
  is the object's (histograms of the colours inside the render and in the ring), weighted by
  how sure the segmentation is there;
* region (``w_region``): along the render's contour (a band of `region_band` cells), its
  blurred silhouette against the posterior that a pixel is the object, from colour
  histograms of the test image in that band at the current pose (`region_statistics`).

With ``occlusion`` > 0 the pixels that neither the object's model nor the background explains
leave the colour and gradient terms (`drwlc.refine.robust.occlusion_mask`, after a trimmed
refit of the light so that the occluder does not skew it). Each term's residuals go through an
M-estimator (``m_estimator``, at the scale ``huber`` or, with ``robust_scale`` > 0, at that
multiple of the term's own robust scale at the fitted pose).

Image and model are compared blurred (a Gaussian of `blur` grid cells, coarse to fine over the
levels): a render's silhouette is sharp, so unblurred its Jacobian is a few huge values at the
edges and Gauss-Newton takes tiny steps; blurred, the basin widens and the steps are the ones
the loss needs. Residuals are M-estimator-weighted (iteratively reweighted least squares) and each
term is a mean over its residuals, so the weights of params.yaml mean the same at any crop size. The colour
model and the segmentation are fitted at the current pose and held fixed while a step is
judged, so costs compare like with like. The score (``score``) is the normalised
cross-correlation of the crop with M (ncc: how well the render at this pose explains the
image, 1 at a perfect match) or `drwlc.refine.robust.robust_score` (robust: region and edge
agreement, which light, shadows and occluders move less).
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from drwlc.refine.robust import colour_posterior, m_cost, m_weights, occlusion_mask, robust_scale, robust_score



@dataclass
class ColourModel:
    """The pose-dependent parts of the image model, fitted at one render."""

    gain: np.ndarray        # (3,)
    offset: np.ndarray      # (3,)
    background: np.ndarray  # (N, 3)
    trust: np.ndarray       # (N,) how near the background estimate is to background actually seen
    p_object: np.ndarray    # (N,) segmentation: the chance each pixel's colour is the object's
    confidence: np.ndarray  # (N,) |2 p - 1|
    occluded: np.ndarray | None = None  # (N,) bool: kept out of colour and gradient (`robust.occlusion_mask`)
    scales: list | None = None          # each term's M-estimator scale, fixed with the model
    region: tuple | None = None         # (band (N,) weight, P(object | colour) (N,)) of the region term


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


def fit_colour_model(image: np.ndarray, rgb: np.ndarray, alpha: np.ndarray, ring: np.ndarray, shape,
                     occlusion: float = 0.0, region_band: float = 0.0, light_ramp: bool = False,
                     normals: np.ndarray | None = None) -> ColourModel:
    """Fit gain, offset, background and segmentation to the crop (N pixels; `ring` (N,) bool),
    with `occlusion` > 0 the mask of pixels neither object nor background explains, with
    `region_band` > 0 the region term's band and colour statistics (`region_statistics`), and
    with the render's camera-frame `normals` (N, 3) the gain a light on them (`fit_gain_field`)."""
    free = ring & (alpha < 0.05)
    if free.sum() < 4:  # the render covers the ring: any free pixel stands in
        free = alpha < 0.05
    background = fill_background(image, free, shape)
    gain, offset = fit_affine(image - (1.0 - alpha)[:, None] * background, rgb, alpha)
    p = object_posterior(image, alpha, free)
    gh, gw = shape
    near = cv2.GaussianBlur(free.astype(np.float64).reshape(gh, gw), (0, 0), max(1.0, 0.05 * max(gh, gw)))
    trust = np.clip(near.reshape(-1) / max(float(near.max()), 1e-6), 0.0, 1.0)
    occluded = np.zeros(alpha.shape, bool)
    if occlusion > 0 and (alpha > 0.5).sum() >= 8:
        # An occluder skews the light's fit, and then its own residual hides among the skewed
        # rest: fit again on the best-explained 70% of the render (trimmed least squares), then
        # mask what neither the object's model nor the background explains.
        e = np.linalg.norm(image - (gain * rgb + offset * alpha[:, None]) - (1.0 - alpha)[:, None] * background, axis=1)
        seen = np.where(e <= np.quantile(e[alpha > 0.5], 0.7), alpha, 0.0)
        gain, offset = fit_affine(image - (1.0 - alpha)[:, None] * background, rgb, seen, alpha)
        modelled = gain * rgb + offset * alpha[:, None] + (1.0 - alpha)[:, None] * background
        occluded = occlusion_mask(image, modelled, background, alpha, occlusion)
        seen = np.where(occluded, 0.0, alpha)
        gain, offset = fit_affine(image - (1.0 - alpha)[:, None] * background, rgb, seen, alpha)
    if light_ramp:  # a light from one side: the gain varies linearly across the crop (`fit_ramp`)
        seen = np.where(occluded, 0.0, alpha)
        gain, offset = fit_ramp(image - (1.0 - alpha)[:, None] * background, rgb, seen, alpha, shape)
    elif normals is not None:  # a light of its own on the object's surface: ambient + directional
        seen = np.where(occluded, 0.0, alpha)
        gain, offset = fit_gain_field(image - (1.0 - alpha)[:, None] * background, rgb, seen, alpha, normals)
    region = region_statistics(image, alpha, shape, region_band) if region_band > 0 else None
    return ColourModel(gain, offset, background, trust, p, np.abs(2.0 * p - 1.0), occluded, region=region)


def region_statistics(image: np.ndarray, alpha: np.ndarray, shape, band: float):
    """The region term's band around the render's contour and the test image's colour posterior
    there, at the current pose (re-estimated at every step, as M3T's refiner does).

    The band: pixels whose silhouette, blurred by `band` grid cells, is neither 0 nor 1, i.e.
    the pixels along lines normal to the contour out to about twice `band` on each side; its
    weight (N,) peaks at the contour. Object colours are the band's pixels the render covers
    (weighted by A), background the band's pixels it leaves free (by 1 - A): local statistics,
    like the region trackers' lines, so a floor far from the object does not enter. Returns
    (weight (N,), P(object | colour) (N,))."""
    gh, gw = shape
    spread = cv2.GaussianBlur((alpha > 0.5).astype(np.float64).reshape(gh, gw), (0, 0), band,
                              borderType=cv2.BORDER_REPLICATE).reshape(-1)
    weight = np.clip(4.0 * spread * (1.0 - spread), 0.0, 1.0)  # 1 on the contour, 0 off the band
    p = colour_posterior(image, weight * alpha, weight * (1.0 - alpha))
    return weight, p


def fill_background(image: np.ndarray, free: np.ndarray, shape) -> np.ndarray:
    """The background (N, 3): the image where `free`, and inside the detection box a smooth fill
    from the free pixels around it (normalised convolution), so a patterned floor is followed
    near the object's edges where a single colour would not be."""
    gh, gw = shape
    if not free.any():
        return np.ones_like(image)
    sigma = max(1.0, 0.12 * max(gh, gw))
    w = free.astype(np.float64).reshape(gh, gw)
    num = cv2.GaussianBlur((image * w.reshape(-1, 1)).reshape(gh, gw, 3), (0, 0), sigma, borderType=cv2.BORDER_REPLICATE)
    den = cv2.GaussianBlur(w, (0, 0), sigma, borderType=cv2.BORDER_REPLICATE)
    mean = image[free].mean(0)
    fill = np.where((den > 1e-3)[..., None], num / np.maximum(den, 1e-3)[..., None], mean).reshape(-1, 3)
    return np.where(free[:, None], image, fill)


def fit_affine(target: np.ndarray, rgb: np.ndarray, w: np.ndarray, alpha: np.ndarray | None = None,
               ridge: float = 1e-3):
    """Per channel, gain and offset minimising sum w (target - g C - b A)^2 over pixels weighted
    by `w` (A, unless occluded pixels are left out; `alpha` A, default `w`); a little ridge
    toward g = 1, b = 0 keeps a flat or tiny object from a degenerate fit."""
    alpha = w if alpha is None else alpha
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


def fit_ramp(target: np.ndarray, rgb: np.ndarray, w: np.ndarray, alpha: np.ndarray, shape, ridge: float = 1e-3):
    """Per channel, a gain that varies linearly across the crop, g0 + gx x + gy y (x, y in
    [-1, 1] over the grid), and an offset (`fit_gain_field`): the first order of a directional
    light the rig's baked light lacks, seen in the image plane."""
    gh, gw = shape
    yy, xx = np.meshgrid(np.linspace(-1.0, 1.0, gh), np.linspace(-1.0, 1.0, gw), indexing="ij")
    return fit_gain_field(target, rgb, w, alpha, np.stack([xx.reshape(-1), yy.reshape(-1)], 1), ridge)


def fit_gain_field(target: np.ndarray, rgb: np.ndarray, w: np.ndarray, alpha: np.ndarray, fields: np.ndarray,
                   ridge: float = 1e-3):
    """Per channel, a gain linear in per-pixel `fields` (N, k), g0 + fields @ g, and an offset,
    minimising sum w (target - g C - b A)^2 in closed form. With the render's camera-frame
    surface normals as the fields, g0 + n . g is an ambient plus a directional light (its
    first order, unclamped) relative to the light baked into C. Returns (gain (N, 3), offset
    (3,)); a little ridge toward g = 1, b = 0 as in `fit_affine`."""
    n = max(float(w.sum()), 1e-6)
    k = fields.shape[1]
    prior = np.zeros(k + 2)
    prior[0] = 1.0
    gain, offset = np.empty_like(rgb), np.empty(3)
    for c in range(3):
        basis = np.concatenate([rgb[:, c:c + 1], rgb[:, c:c + 1] * fields, alpha[:, None]], 1)  # (N, k + 2)
        a = (basis * w[:, None]).T @ basis + ridge * n * np.eye(k + 2)
        coef = np.linalg.solve(a, (basis * w[:, None]).T @ target[:, c] + ridge * n * prior)
        gain[:, c] = np.clip(coef[0] + fields @ coef[1:k + 1], 0.2, 5.0)
        offset[c] = np.clip(coef[k + 1], -1.0, 1.0)
    return gain, offset


def object_posterior(image: np.ndarray, alpha: np.ndarray, background: np.ndarray) -> np.ndarray:
    """P(object | colour) a pixel, from colour histograms of the render (weighted by A) and of
    the `background` pixels (N,) bool."""
    return colour_posterior(image, alpha, background)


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


def _pair_keep(keep: np.ndarray, shape) -> np.ndarray:
    """Of `_differences`' pairs (M,), whether both pixels are kept."""
    gh, gw = shape
    k = keep.reshape(gh, gw)
    return np.concatenate([(k[:, 1:] & k[:, :-1]).reshape(-1), (k[1:] & k[:-1]).reshape(-1)]).astype(np.float64)


def terms(image, rgb, alpha, j_rgb, j_alpha, model: ColourModel, shape, sigma: float, cfg):
    """[(weight, residuals (M,), their Jacobian (M, 6) or None)] of the three terms, and the
    modelled image (N, 3); `image` comes blurred by `sigma` already."""
    g, b, bg = model.gain, model.offset, model.background
    pred = g * rgb + b * alpha[:, None] + (1.0 - alpha)[:, None] * bg
    r_colour = image - blur(pred, shape, sigma)               # (N, 3)
    out = []
    j_colour = None
    if j_rgb is not None:
        j_colour = -blur(np.broadcast_to(g, rgb.shape)[:, :, None] * j_rgb + (b - bg)[:, :, None] * j_alpha[:, None, :], shape, sigma)
    keep = None if model.occluded is None or not model.occluded.any() else ~model.occluded
    if cfg.w_colour:
        # A pixel counts as far as the model can say what it shows: the object where the render
        # has it, the background near where background is seen (`trust`); elsewhere the fill
        # behind the object is a guess.
        w = np.sqrt(np.clip(blur(alpha, shape, sigma) + model.trust, 0.0, 1.0))[:, None]
        if keep is not None:
            w = w * keep[:, None]
        out.append((cfg.w_colour, (w * r_colour).reshape(-1),
                    None if j_colour is None else (w[:, :, None] * j_colour).reshape(-1, 6)))
    if cfg.w_gradient:
        r_grad = _differences(r_colour, shape)
        j_grad = None if j_colour is None else _differences(j_colour, shape).reshape(-1, 6)
        if keep is not None:  # a difference counts only if neither of its pixels is occluded
            pair = _pair_keep(keep, shape)
            r_grad = r_grad * pair[:, None]
            j_grad = None if j_grad is None else (j_grad.reshape(-1, 3, 6) * pair[:, None, None]).reshape(-1, 6)
        out.append((cfg.w_gradient, r_grad.reshape(-1), j_grad))
    if cfg.w_silhouette:
        c = blur(model.confidence, shape, sigma)
        r_sil = c * (blur(alpha, shape, sigma) - blur(model.p_object, shape, sigma))
        out.append((cfg.w_silhouette, r_sil, None if j_alpha is None else c[:, None] * blur(j_alpha, shape, sigma)))
    if cfg.w_region and model.region is not None:
        out.append((cfg.w_region, *region_residuals(alpha, j_alpha, model, shape, sigma)))
    return out, pred


def region_residuals(alpha: np.ndarray, j_alpha, model: ColourModel, shape, sigma: float):
    """The region term alone: residuals (N,) c (blur(A) - P) and their Jacobian (N, 6) or None."""
    band, p = model.region
    c = band * np.abs(2.0 * p - 1.0)  # where the band's colours say object or background
    return c * (blur(alpha, shape, sigma) - p), None if j_alpha is None else c[:, None] * blur(j_alpha, shape, sigma)


def evaluate(image, blurred, rgb, alpha, j_rgb, j_alpha, shape, ring, sigma, cfg,
             model: ColourModel | None = None, normals: np.ndarray | None = None) -> Evaluation:
    """The cost, Gauss-Newton system and score of a render of the crop `image` (N, 3) (and the
    crop blurred by `sigma` cells, `blurred`); the colour model is fitted here (a light on the
    render's `normals` (N, 3) when given) unless one is given (to judge a step with the model
    of the pose it started from)."""
    model = model or fit_colour_model(image, rgb, alpha, ring, shape, cfg.occlusion,
                                      cfg.region_band if cfg.w_region else 0.0, cfg.light_ramp, normals)
    parts, pred = terms(blurred, rgb, alpha, j_rgb, j_alpha, model, shape, sigma, cfg)
    if model.scales is None:  # each term's M-estimator scale, from its residuals at the model's pose
        model.scales = [cfg.robust_scale * robust_scale(r) if cfg.robust_scale > 0 else cfg.huber
                        for _, r, _ in parts]
    cost, h, grad = 0.0, np.zeros((6, 6)), np.zeros(6)
    for (weight, r, j), k in zip(parts, model.scales):
        if r.size == 0:
            continue
        cost += weight * m_cost(r, k, cfg.m_estimator)
        if j is not None:
            w = weight * m_weights(r, k, cfg.m_estimator) / r.size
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
