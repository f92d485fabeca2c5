"""CoordNet's targets and loss: the visible mask and the object coordinates on the output grid,
with the turns of a symmetric object (``capture.symmetry``) taken into account.

For an n-fold object the coordinate loss is the least over the n turns of the target about z
(the network may settle on any of the equivalent answers, and PnP then gives an equivalent pose).
A body of revolution has no azimuth to learn: its targets are turned about z so that every
crop is seen from azimuth 0 (`canonical_points`), and its poses carry that azimuth.
"""

from __future__ import annotations

import math

import numpy as np
import torch
from torch.nn import functional as F

from drwlc.geometry.pose6d import rotation_about
from drwlc.geometry.symmetry import symmetry_period

Z = np.array([0.0, 0.0, 1.0])


def grid_targets(visible: np.ndarray, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Visible alpha (N, S, S) and object points (N, S, S, 3) -> on the (S/2, S/2) grid: the
    visible share of each cell (N, S/2, S/2) and the alpha-weighted mean point (N, S/2, S/2, 3)."""
    n, s = visible.shape[:2]
    v = visible.reshape(n, s // 2, 2, s // 2, 2)
    p = points.reshape(n, s // 2, 2, s // 2, 2, 3)
    share = v.mean((2, 4))
    mean = (p * v[..., None]).sum((2, 4)) / np.maximum(v.sum((2, 4)), 1e-6)[..., None]
    return share.astype(np.float32), mean.astype(np.float32)


def canonical_points(points: np.ndarray, r: np.ndarray, t: np.ndarray) -> np.ndarray:
    """Points (N, ..., 3) of a body of revolution turned about z so that each crop's camera is at
    azimuth 0: p' = Rz(-a) p, with a the azimuth of the camera centre -R^T t."""
    centre = -np.einsum("nji,nj->ni", r, t)
    a = np.arctan2(centre[:, 1], centre[:, 0])
    c, s = np.cos(-a), np.sin(-a)
    x, y = points[..., 0], points[..., 1]
    shape = (-1,) + (1,) * (points.ndim - 2)
    c, s = c.reshape(shape), s.reshape(shape)
    return np.stack([c * x - s * y, s * x + c * y, points[..., 2]], -1)


def symmetry_turns(symmetry) -> torch.Tensor:
    """(K, 3, 3) the rotations about z under which the coordinate targets are equivalent: the
    n turns of an n-fold symmetry, the identity alone otherwise."""
    period = symmetry_period(symmetry)
    k = int(round(360.0 / period)) if period else 1
    return torch.tensor(np.stack([rotation_about(Z, 2 * math.pi * i / k) for i in range(k)]), dtype=torch.float32)


def coord_loss(logits: torch.Tensor, coords: torch.Tensor, share: torch.Tensor, target: torch.Tensor,
               turns: torch.Tensor, w_mask: float, w_coords: float) -> tuple[torch.Tensor, dict]:
    """The loss of a batch: BCE of the mask logits (B, G, G) against the visible share (B, G, G),
    plus the L1 of the coordinates (B, 3, G, G) on the cells at least half visible against the
    normalised target (B, G, G, 3), the least over the target's `turns` (K, 3, 3) per crop."""
    mask_term = F.binary_cross_entropy_with_logits(logits, share)
    fg = (share >= 0.5).float()
    pred = coords.permute(0, 2, 3, 1)                                  # (B, G, G, 3)
    turned = torch.einsum("kij,bhwj->kbhwi", turns, target)            # (K, B, G, G, 3)
    l1 = (turned - pred[None]).abs().sum(-1)                           # (K, B, G, G)
    per_crop = (l1 * fg[None]).sum((-1, -2)) / fg.sum((-1, -2)).clamp(min=1.0)
    coord_term = per_crop.min(0).values.mean()
    total = w_mask * mask_term + w_coords * coord_term
    return total, {"mask": float(mask_term.detach()), "coords": float(coord_term.detach())}
