"""Robust pieces of refinement: the Huber M-estimator, and the score that chooses among starts
and decides whether a refined pose is kept.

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


def m_weights(r: np.ndarray, k: float) -> np.ndarray:
    """Iteratively-reweighted-least-squares weights w(r) of the Huber M-estimator at scale k."""
    a = np.abs(r) / k
    return np.where(a <= 1.0, 1.0, 1.0 / np.maximum(a, 1e-12))


def m_cost(r: np.ndarray, k: float) -> float:
    """The mean Huber cost rho(r) at scale k (rho ~ r^2 / 2 near 0, linear beyond k)."""
    if r.size == 0:
        return 0.0
    a = np.abs(r) / k
    rho = np.where(a <= 1.0, 0.5 * a * a, a - 0.5)
    return float(k * k * np.mean(rho))
