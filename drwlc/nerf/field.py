"""The radiance field: a point goes in; density sigma and degree-2 SH colour coefficients come out.

The one interface between fields and the renderer (`Field`):

* ``field.aabb``: (2, 3) box outside which the field is empty;
* ``field.density(x)``: sigma (N,) for points (N, 3);
* ``field.query(x)``: (sigma (N,), sh (N, 27));
* optionally ``field.log_density(x)``: log sigma (N,) without the activation's clamp (the
  NerfTree has it), which `density_normals` differentiates where present.

`GridField` is the network (multi-resolution dense feature grids over the box, trilinear
interpolation, a small MLP); `drwlc.nerf.tree.NerfTree` is the baked replacement that
evaluates no network. Both map raw outputs through the same `density_activation`.
"""

from __future__ import annotations

from typing import Protocol, Sequence

import torch
import torch.nn as nn
import torch.nn.functional as F

from drwlc.nerf.sh import SH_CHANNELS

INIT_DENSITY = 2.0  # sigma everywhere at the start, per scene unit of the reference rig (`train.scene_scale`)
RAW_SIGMA_MAX = 12.0  # exp(12) ~ 1.6e5: far more than opaque at any step used here


def density_activation(raw: torch.Tensor) -> torch.Tensor:
    """sigma = exp(raw), clamped above; the tree interpolates raw values and applies this too."""
    return torch.exp(raw.clamp(max=RAW_SIGMA_MAX))


def _log_density(field, x: torch.Tensor) -> torch.Tensor:
    if hasattr(field, "log_density"):
        return field.log_density(x)
    # The log keeps the direction but not the vanishing scale of a saturated density.
    return torch.log(field.density(x).clamp(min=1e-30))


def density_normals(field, x: torch.Tensor, step: float = 0.0, eps: float = 1e-8) -> torch.Tensor:
    """Unit surface normals (N, 3) at points `x` (N, 3), world frame: the negative normalised
    gradient of log density (density rises into the object, so this points out of it); zero
    where the gradient vanishes (empty space). Detached: normals carry no gradient to a pose.

    `step` > 0: central differences `step` apart (6 density queries a point), which smooths
    the gradient over that scale; 0: the exact gradient by autograd in `x` (the tree's
    trilinear interpolation and the network's grids are differentiable there), which inside
    a NerfTree is piecewise constant per fine voxel and noisy. Measured on the demo tree
    (relit vs simulator under a low light from the other side, docs/experiments.md): exact
    25.8 dB, step = 1 fine voxel 26.3, 3 fine voxels (one coarse voxel) 26.6, 6 fine 26.5.
    """
    x = x.detach()
    if step > 0:
        e = torch.eye(3, dtype=x.dtype) * step
        with torch.no_grad():
            g = torch.stack([(_log_density(field, x + e[i]) - _log_density(field, x - e[i])) / (2 * step)
                             for i in range(3)], -1)
    else:
        with torch.enable_grad():
            xg = x.requires_grad_(True)
            (g,) = torch.autograd.grad(_log_density(field, xg).sum(), xg, allow_unused=True)
        if g is None:
            return torch.zeros_like(x)
    norm = g.norm(dim=-1, keepdim=True)
    return torch.where(norm > eps, -g / norm.clamp(min=eps), torch.zeros_like(g))


class Field(Protocol):
    aabb: torch.Tensor

    def density(self, x: torch.Tensor) -> torch.Tensor: ...

    def query(self, x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]: ...


def axis_resolutions(aabb: torch.Tensor, max_res: int) -> list[int]:
    """Cells per axis (x, y, z) so that cells are cubes and the longest axis has `max_res`."""
    ext = (aabb[1] - aabb[0]).tolist()
    m = max(ext)
    return [max(2, int(round(max_res * e / m))) for e in ext]


class GridField(nn.Module):
    """Multi-resolution dense feature grids + small MLP -> (sigma, SH coefficients).

    Each level is a dense grid of `features` channels at vertices of cubic cells (the
    longest box axis has `res` cells); the level features are concatenated and fed to
    ``hidden`` ReLU units; density comes from that layer, the SH coefficients from one
    more hidden layer. Only `density` is needed for occupancy and coarse samples.
    """

    def __init__(self, aabb, levels: Sequence[int] = (16, 32, 64, 128), features: int = 4,
                 hidden: int = 64, init_density: float = INIT_DENSITY):
        super().__init__()
        aabb = torch.as_tensor(aabb, dtype=torch.float32).reshape(2, 3)
        self.register_buffer("aabb", aabb)
        self.levels = [int(r) for r in levels]
        self.features = int(features)
        self.hidden = int(hidden)
        self.grids = nn.ParameterList()
        for r in self.levels:
            nx, ny, nz = axis_resolutions(aabb, r)
            self.grids.append(nn.Parameter(torch.empty(1, features, nz + 1, ny + 1, nx + 1).uniform_(-1e-2, 1e-2)))
        enc = len(self.levels) * features
        self.l1 = nn.Linear(enc, hidden)
        self.sigma_head = nn.Linear(hidden, 1)
        self.l2 = nn.Linear(hidden, hidden)
        self.color_head = nn.Linear(hidden, SH_CHANNELS)
        with torch.no_grad():
            self.sigma_head.bias.fill_(float(torch.log(torch.tensor(init_density))))
            self.sigma_head.weight.mul_(0.1)
            self.color_head.weight.mul_(0.1)
            self.color_head.bias.zero_()

    def config(self) -> dict:
        return {"aabb": self.aabb.tolist(), "levels": self.levels, "features": self.features, "hidden": self.hidden}

    def grid_parameters(self):
        return list(self.grids)

    def mlp_parameters(self):
        return [p for n, p in self.named_parameters() if not n.startswith("grids")]

    def encode(self, x: torch.Tensor) -> torch.Tensor:
        u = (x - self.aabb[0]) / (self.aabb[1] - self.aabb[0]) * 2.0 - 1.0
        u = u.reshape(1, -1, 1, 1, 3)
        feats = [F.grid_sample(g, u, mode="bilinear", padding_mode="border", align_corners=True)
                 .reshape(self.features, -1) for g in self.grids]
        return torch.cat(feats, 0).t()

    def _hidden(self, x):
        return F.relu(self.l1(self.encode(x)))

    def density(self, x: torch.Tensor) -> torch.Tensor:
        return density_activation(self.sigma_head(self._hidden(x))[:, 0])

    def query(self, x: torch.Tensor):
        h = self._hidden(x)
        sigma = density_activation(self.sigma_head(h)[:, 0])
        sh = self.color_head(F.relu(self.l2(h)))
        return sigma, sh
