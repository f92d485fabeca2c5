"""Robust pieces of refinement: M-estimator weights, the occlusion mask, and the score that
chooses among starts and decides whether a refined pose is kept.

Raw-colour agreement (the normalised cross-correlation of crop and modelled image) rewards a
pose for explaining a shadow, an occluder or a lamp's gradient across the floor; it is the
refiner's judge, so a wrong pose that explains the clutter better wins. The robust score reads
two things that light and clutter change little:

* region: how well the render's silhouette A separates the crop's colours, with the colour
  statistics of the test image itself, independent of the pose (object colours from inside the
  detection box, background from the ring outside it), so that every pose of a detection is
  judged by the same segmentation: the mean over the crop of 1 - |A - P(object | colour)|,
  each pixel weighted by how sure the segmentation is there (|2 P - 1|);
* edges: where the render has an edge (silhouette or texture), whether the image has one in
  the same orientation: |cos| of the angle between the two gradients, times the image edge's
  strength against the crop's median strength m / (m + median m), weighted by the render
  edge's strength. Orientations up to sign: the silhouette's polarity depends on the
  background. Invariant to the image's gain and offset; an occluded or shadowed edge costs
  only its share.

The score is their weighted mean (`score_edge_share`), in [0, 1].
"""

from __future__ import annotations

import numpy as np

HIST_BINS = 8  # per channel
LUMA = np.array([0.299, 0.587, 0.114])
MAD_TO_SIGMA = 1.4826  # a normal distribution's sigma from its median absolute deviation


def colour_index(image: np.ndarray) -> np.ndarray:
    """Each pixel's (N, 3) colour histogram bin (N,)."""
    q = np.clip((image * HIST_BINS).astype(np.int64), 0, HIST_BINS - 1)
    return (q[:, 0] * HIST_BINS + q[:, 1]) * HIST_BINS + q[:, 2]


def colour_posterior(image: np.ndarray, w_object: np.ndarray, w_background: np.ndarray) -> np.ndarray:
    """P(object | colour) (N,) from colour histograms of the pixels weighted by `w_object` and by
    `w_background` (N,) each (a little mass in every bin: an unseen colour is 0.5)."""
    idx = colour_index(image)
    bins = HIST_BINS ** 3
    h_obj = np.bincount(idx, weights=w_object.astype(np.float64), minlength=bins) + 1e-3
    h_bg = np.bincount(idx, weights=w_background.astype(np.float64), minlength=bins) + 1e-3
    f, b = h_obj[idx] / h_obj.sum(), h_bg[idx] / h_bg.sum()
    return f / (f + b)


def region_agreement(alpha: np.ndarray, p_object: np.ndarray) -> float:
    """Confidence-weighted mean of 1 - |A - P| (see the module docstring)."""
    c = np.abs(2.0 * p_object - 1.0)
    den = float(c.sum())
    return float((c * (1.0 - np.abs(alpha - p_object))).sum() / den) if den > 1e-9 else 0.0


def _grid_gradients(field: np.ndarray, shape) -> tuple[np.ndarray, np.ndarray]:
    gy, gx = np.gradient(field.reshape(shape))
    return gx.reshape(-1), gy.reshape(-1)


def edge_agreement(image: np.ndarray, rendered: np.ndarray, shape) -> float:
    """Render-edge-weighted orientation agreement of image (N, 3) and render (N, 3) gradients."""
    ix, iy = _grid_gradients(image @ LUMA, shape)
    rx, ry = _grid_gradients(rendered @ LUMA, shape)
    m_image, m_render = np.hypot(ix, iy), np.hypot(rx, ry)
    den = float(m_render.sum())
    if den < 1e-9:
        return 0.0
    tau = max(float(np.median(m_image)), 1e-4)
    cos = np.abs(ix * rx + iy * ry) / np.maximum(m_image * m_render, 1e-12)
    return float((m_render * cos * m_image / (m_image + tau)).sum() / den)


def robust_score(image: np.ndarray, rendered: np.ndarray, alpha: np.ndarray, ring: np.ndarray, shape,
                 edge_share: float) -> float:
    """The score of a pose (see the module docstring): the crop (N, 3), the modelled object
    premultiplied by its opacity (N, 3), its opacity A (N,), the ring (N,) bool outside the box."""
    if ring.any() and (~ring).any():
        region = region_agreement(alpha, colour_posterior(image, ~ring, ring))
    else:
        region = 0.0
    edges = edge_agreement(image, rendered, shape) if edge_share > 0 else 0.0
    return (1.0 - edge_share) * region + edge_share * edges


def robust_scale(r: np.ndarray, floor: float = 1e-3) -> float:
    """A residual's scale that outliers do not move: 1.4826 x its median absolute value."""
    return max(MAD_TO_SIGMA * float(np.median(np.abs(r))) if r.size else 0.0, floor)


def m_weights(r: np.ndarray, k: float, kind: str) -> np.ndarray:
    """Iteratively-reweighted-least-squares weights w(r) of the M-estimator `kind` at scale k."""
    a = np.abs(r) / k
    if kind == "cauchy":
        return 1.0 / (1.0 + a * a)
    if kind == "tukey":
        return np.where(a < 1.0, (1.0 - a * a) ** 2, 0.0)
    return np.where(a <= 1.0, 1.0, 1.0 / np.maximum(a, 1e-12))  # huber


def m_cost(r: np.ndarray, k: float, kind: str) -> float:
    """The mean M-estimator cost rho(r) of `kind` at scale k (rho ~ r^2 / 2 near 0)."""
    if r.size == 0:
        return 0.0
    a = np.abs(r) / k
    if kind == "cauchy":
        rho = 0.5 * np.log1p(a * a)
    elif kind == "tukey":
        rho = np.where(a < 1.0, (1.0 - (1.0 - a * a) ** 3) / 6.0, 1.0 / 6.0)
    else:
        rho = np.where(a <= 1.0, 0.5 * a * a, a - 0.5)
    return float(k * k * np.mean(rho))


def occlusion_mask(image: np.ndarray, modelled: np.ndarray, background: np.ndarray, alpha: np.ndarray,
                   threshold: float) -> np.ndarray:
    """Pixels (N,) bool that neither the object's model nor the background explains: on the
    render (A > 0.5), colour farther than `threshold` scales from the modelled image's
    (`modelled` (N, 3): the object over the background by its opacity) and from the
    background's (an occluder in front, a shadow or a highlight the model lacks). The scale is
    the median norm of the render's own colour residuals, so the mask follows each image's noise
    and light; at most half the render is masked (beyond that the pose is wrong, not occluded).
    """
    on = alpha > 0.5
    if threshold <= 0 or on.sum() < 8:
        return np.zeros(alpha.shape, bool)
    e_object = np.linalg.norm(image - modelled, axis=1)
    e_background = np.linalg.norm(image - background, axis=1)
    k = threshold * max(float(np.median(e_object[on])), 0.02)  # a norm's median: already a scale
    out = on & (e_object > k) & (e_background > k)
    if out.sum() > 0.5 * on.sum():  # then the model is wrong here, not occluded: mask the worst half only
        cut = np.quantile(e_object[on], 0.5)
        out &= e_object > cut
    return out


CENSUS_OFFSETS = ((0, 1), (1, 0), (1, 1), (1, -1), (0, 2), (2, 0))  # (dy, dx) grid cells: each pair once


def census_agreement(image: np.ndarray, rendered: np.ndarray, alpha: np.ndarray, shape) -> float:
    """The soft census transform's agreement of crop and render inside the silhouette, in [-1, 1].

    For each pixel pair (p, p + offset) both well inside the render (A > 0.9, so the
    silhouette's own edge against black does not count), tanh of the luminance difference
    over the crop's (or the render's) median absolute difference: the order of the two
    brightnesses, softly. The score is the render-confidence-weighted mean of the products:
    a monotone change of the image's light leaves it alone, a shadow across the object moves
    only the pairs it crosses, and the front of an object against its back disagree where
    their markings differ (a silhouette and a colour histogram are alike for both). 0 where
    the render has no texture."""
    gh, gw = shape
    li, lr = (image @ LUMA).reshape(gh, gw), (rendered @ LUMA).reshape(gh, gw)
    inside = (alpha > 0.9).reshape(gh, gw)
    di, dr, both = [], [], []
    for dy, dx in CENSUS_OFFSETS:
        a = (slice(0, gh - dy), slice(max(0, -dx), gw - max(0, dx)))
        b = (slice(dy, gh), slice(max(0, dx), gw + min(0, dx)))
        di.append((li[b] - li[a]).ravel())
        dr.append((lr[b] - lr[a]).ravel())
        both.append((inside[a] & inside[b]).ravel())
    di, dr, both = np.concatenate(di), np.concatenate(dr), np.concatenate(both)
    if both.sum() < 8:
        return 0.0
    di, dr = di[both], dr[both]
    si = np.tanh(di / max(float(np.median(np.abs(di))), 1e-3))
    sr = np.tanh(dr / max(float(np.median(np.abs(dr))), 1e-3))
    w = np.abs(sr)
    return float((w * si * sr).sum() / max(float(w.sum()), 1e-9))


def choice_features(image: np.ndarray, rendered: np.ndarray, alpha: np.ndarray, ring: np.ndarray, shape) -> dict:
    """What a candidate's choice can be read from, beside its score: the robust score's two
    parts (`region`, `edges`) and the soft census inside the silhouette (`census`)."""
    region = region_agreement(alpha, colour_posterior(image, ~ring, ring)) if ring.any() and (~ring).any() else 0.0
    return {"region": region, "edges": edge_agreement(image, rendered, shape),
            "census": census_agreement(image, rendered, alpha, shape)}
