"""The renderer: one API, any field behind it (the network while fitting, the NerfTree after).

``Renderer(field, occupancy, sampling)`` renders rays with valid (coarse) then pivotal
(fine) sampling and composites them on a background colour. `render_c2w` and
`render_viewpoints` render whole views and are what every later stage calls:

* inputs are camera-to-world matrices (N, 4, 4) or viewpoints (N, 3) of (theta, phi, gamma)
  in the `drwlc.geometry` convention, numpy or torch;
* outputs are a `RenderResult` with ``rgb`` (N, H, W, 3) in [0, 1], ``alpha`` (N, H, W) the
  accumulated opacity, and ``depth`` (N, H, W) the expected z-depth (distance along the
  camera's viewing axis, as the simulator's depth) of what the ray meets, 0 where alpha is 0;
* with ``normals=True`` also ``normals`` (N, H, W, 3): world-frame surface normals (the negative
  normalised density gradient, `drwlc.nerf.field.density_normals`) composited with the render
  weights, so their length is at most alpha (normalise before shading; `drwlc.nerf.relight`
  does). The gradient is taken by central differences one coarse occupancy voxel apart
  (`Renderer.normal_step`; the best of the steps measured on the demo tree). Normal maps always
  take the torch path (the compiled marcher has no normals) and carry no gradient; renders
  without them are unchanged;
* autograd is on exactly when the pose input is a tensor that requires grad (or when
  ``grad=True``): then the images are differentiable with respect to the pose. Otherwise the
  fast path runs: for a NerfTree the compiled ray marcher (`drwlc.nerf.march`, falling back
  to torch with one warning when it cannot compile), else torch under ``torch.no_grad()``.

`render_jacobian` gives rgb, alpha and their forward-mode Jacobians with respect to pose
parameters (through the rays' derivatives), for render-and-compare refinement.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np
import torch

from drwlc.geometry.viewpoint import viewpoint_to_c2w
from drwlc.nerf import march
from drwlc.nerf.field import density_normals
from drwlc.nerf.rays import Intrinsics, camera_rays
from drwlc.nerf.sampling import packed_weights, pivotal_samples, ray_bounds, ray_sum, valid_samples
from drwlc.nerf.sh import sh_basis, sh_to_rgb
from drwlc.nerf.tree import NerfTree


@dataclass
class SamplingConfig:
    """How rays are sampled; identical for the network and the tree."""

    step: float                    # coarse step along the ray, scene units
    pivot_threshold: float = 1e-3  # coarse weight above which an interval is a pivot
    per_pivot: int = 4             # fine samples per pivot interval
    dilate: int = 1                # neighbouring intervals refined on each side of a pivot
    max_pivots: int = 3            # at most this many pivots a ray (the heaviest); 0: no limit
    near: float = 0.05             # nothing nearer than this to the camera
    bounds_pool: int = 4           # whole-view renders bound rays by blocks of this many voxels a side

    def to_dict(self) -> dict:
        return asdict(self)


@dataclass
class RenderResult:
    rgb: torch.Tensor    # (N, H, W, 3)
    alpha: torch.Tensor  # (N, H, W)
    depth: torch.Tensor  # (N, H, W)
    stats: dict
    normals: torch.Tensor | None = None  # (N, H, W, 3) world frame, length <= alpha; only when asked

    def __getitem__(self, key):
        return getattr(self, key)

    def keys(self):
        return ("rgb", "alpha", "depth") if self.normals is None else ("rgb", "alpha", "depth", "normals")


def _background(bg, dtype=torch.float32) -> torch.Tensor:
    if bg is None:
        return torch.ones(3, dtype=dtype)
    b = torch.as_tensor(bg, dtype=dtype).reshape(-1)
    return b.expand(3).clone() if b.numel() == 1 else b


class Renderer:
    """Valid + pivotal sampling and compositing of a `Field` (see `drwlc.nerf.field`).

    `normal_step`: the central-difference step of normal maps in scene units (None: one
    coarse voxel of `occupancy`; 0: the exact autograd gradient; `density_normals`)."""

    def __init__(self, field, occupancy, sampling: SamplingConfig, background=None,
                 normal_step: float | None = None):
        self.field = field
        self.occupancy = occupancy
        self.sampling = sampling
        self.background = _background(background)
        self.normal_step = float(occupancy.voxel.min()) if normal_step is None else float(normal_step)

    def parameters(self):
        """The field's parameters (none for a NerfTree; frozen for a loaded network)."""
        return list(self.field.parameters()) if hasattr(self.field, "parameters") else []

    def compiled(self) -> bool:
        """Whether renders without gradients take the compiled marcher: the field is a NerfTree
        and the kernels compiled (checked, and compiled on first use, only for a tree)."""
        return isinstance(self.field, NerfTree) and march.available()

    def _arrays(self) -> "march.TreeArrays":
        return self.field.arrays(self.occupancy)

    # ---- rays ---------------------------------------------------------------------------
    def render_rays(self, o: torch.Tensor, d: torch.Tensor, background=None, zscale=None,
                    t_lo=None, t_hi=None, train: bool = False, generator=None, normals: bool = False) -> dict:
        """Render rays (R, 3) with unit directions: rgb (R, 3), alpha (R,), depth (R,) (z-depth
        if `zscale` (R,) is given, else distance along the ray). `t_lo`, `t_hi` (R,) optionally
        bound where each ray is marched (`sampling.ray_bounds`). With `normals`, also
        ``normals`` (R, 3): the weight-composited world-frame surface normals (torch path)."""
        s = self.sampling
        n = o.shape[0]
        bg = self.background if background is None else _background(background)
        wants_grad = torch.is_grad_enabled() and (o.requires_grad or d.requires_grad)
        if not train and not wants_grad and not normals and self.compiled():
            return march.render_rays(self._arrays(), s, o, d, bg, zscale, t_lo, t_hi)
        coarse = valid_samples(self.occupancy, o, d, s.step, s.near, t_lo, t_hi, jitter=train, generator=generator)
        with torch.no_grad():
            pos = o.detach()[coarse.ray] + coarse.t[:, None] * d.detach()[coarse.ray]
            sig_c = self.field.density(pos) if coarse.count else pos.new_zeros(0)
            w_c = packed_weights(sig_c, s.step, coarse.ray, n)
        fine = pivotal_samples(coarse, w_c, s.pivot_threshold, s.per_pivot, s.dilate, s.max_pivots,
                               jitter=train, generator=generator)
        if fine.count:
            pos = o[fine.ray] + fine.t[:, None] * d[fine.ray]
            sigma, sh = self.field.query(pos)
            rgb_s = sh_to_rgb(sh, sh_basis(d)[fine.ray])
            w = packed_weights(sigma, fine.delta, fine.ray, n)
            alpha = ray_sum(w, fine.ray, n)
            rgb = ray_sum(w[:, None] * rgb_s, fine.ray, n)
            tsum = ray_sum(w * fine.t, fine.ray, n)
            if normals:
                normal = ray_sum(w.detach()[:, None] * density_normals(self.field, pos, self.normal_step), fine.ray, n)
        else:
            alpha = o.new_zeros(n) + 0.0 * o.sum()
            rgb = o.new_zeros(n, 3) + 0.0 * o.sum()
            tsum = o.new_zeros(n)
            normal = o.new_zeros(n, 3)
        rgb = rgb + (1.0 - alpha)[:, None] * bg.to(rgb.dtype)
        depth = torch.where(alpha > 1e-4, tsum / alpha.clamp(min=1e-4), torch.zeros_like(tsum))
        if zscale is not None:
            depth = depth * zscale
        out = {"rgb": rgb, "alpha": alpha, "depth": depth, "n_coarse": coarse.count, "n_fine": fine.count}
        if normals:
            out["normals"] = normal
        return out

    # ---- views --------------------------------------------------------------------------
    def render_c2w(self, c2w, size, fov_deg: float | None = None, batch_size: int = 8, background=None,
                   intrinsics: Intrinsics | None = None, grad: bool | None = None,
                   normals: bool = False) -> RenderResult:
        """Render cameras (N, 4, 4) at `size` (int, or (width, height)) with horizontal
        field of view `fov_deg`, or explicit `intrinsics`. `batch_size` cameras go through the
        torch path at a time; the compiled path renders all N in one call. `normals` adds the
        normal map (N, H, W, 3) (torch path)."""
        if intrinsics is None:
            if fov_deg is None:
                raise ValueError("render_c2w needs fov_deg or intrinsics")
            intrinsics = Intrinsics.from_fov(size, fov_deg)
        c2w_t = torch.as_tensor(np.asarray(c2w) if not isinstance(c2w, torch.Tensor) else c2w)
        if c2w_t.ndim == 2:
            c2w_t = c2w_t[None]
        if grad is None:
            grad = c2w_t.requires_grad
        c2w_t = c2w_t.to(torch.float32)
        if not grad and not normals and self.compiled():
            # All cameras in one call; rays start at the box entry (no ray_bounds needed).
            bg = self.background if background is None else _background(background)
            rgb, alpha, depth, (nc, nf) = march.render_views(self._arrays(), self.sampling, c2w_t, intrinsics, bg)
            return RenderResult(rgb, alpha, depth, {"coarse_samples": nc, "fine_samples": nf})
        outs = {"rgb": [], "alpha": [], "depth": [], "normals": []}
        stats = {"coarse_samples": 0, "fine_samples": 0}
        h, w = intrinsics.height, intrinsics.width
        with torch.set_grad_enabled(grad):
            for i in range(0, c2w_t.shape[0], max(1, int(batch_size))):
                cams = c2w_t[i:i + batch_size]
                o, d, zs = camera_rays(cams, intrinsics)
                b = cams.shape[0]
                lo, hi = ray_bounds(self.occupancy, cams, intrinsics, self.sampling.near, self.sampling.bounds_pool)
                r = self.render_rays(o.reshape(-1, 3), d.reshape(-1, 3), background,
                                     zscale=zs.reshape(1, -1).expand(b, -1).reshape(-1),
                                     t_lo=lo.reshape(-1), t_hi=hi.reshape(-1), normals=normals)
                outs["rgb"].append(r["rgb"].reshape(b, h, w, 3))
                outs["alpha"].append(r["alpha"].reshape(b, h, w))
                outs["depth"].append(r["depth"].reshape(b, h, w))
                if normals:
                    outs["normals"].append(r["normals"].reshape(b, h, w, 3))
                stats["coarse_samples"] += r["n_coarse"]
                stats["fine_samples"] += r["n_fine"]
        return RenderResult(torch.cat(outs["rgb"]), torch.cat(outs["alpha"]), torch.cat(outs["depth"]), stats,
                            torch.cat(outs["normals"]) if normals else None)

    def render_jacobian(self, o, d, dO, dD, background=None):
        """Rays o, d (R, 3) (unit d) and their derivatives dO, dD (R, 3, P) with respect to P
        pose parameters -> rgb (R, 3), alpha (R,), J_rgb (R, 3, P), J_alpha (R, P).

        The samples are chosen by the forward pass and held fixed; the derivative flows
        through the sample positions o + t d, the field and the compositing, as autograd on
        `render_rays`. Compiled (forward mode) for a NerfTree; otherwise torch autograd with
        four backward passes (per-ray parameters, one pass an output channel).
        """
        bg = self.background if background is None else _background(background)
        if self.compiled():
            return march.render_jacobian(self._arrays(), self.sampling, o, d, dO, dD, bg)
        o, d = torch.as_tensor(o, dtype=torch.float32), torch.as_tensor(d, dtype=torch.float32)
        dO, dD = torch.as_tensor(dO, dtype=torch.float32), torch.as_tensor(dD, dtype=torch.float32)
        p = torch.zeros(o.shape[0], dO.shape[-1], requires_grad=True)
        with torch.enable_grad():
            r = self.render_rays(o + (dO @ p[:, :, None])[..., 0], d + (dD @ p[:, :, None])[..., 0], bg)
            outs = [r["rgb"][:, c] for c in range(3)] + [r["alpha"]]
            grads = [torch.autograd.grad(v.sum(), p, retain_graph=True, allow_unused=True)[0] for v in outs]
        grads = [torch.zeros_like(p) if g is None else g for g in grads]
        return r["rgb"].detach(), r["alpha"].detach(), torch.stack(grads[:3], 1), grads[3]

    def render_viewpoints(self, viewpoints, size, fov_deg: float, batch_size: int = 8, background=None,
                          intrinsics: Intrinsics | None = None, grad: bool | None = None,
                          normals: bool = False) -> RenderResult:
        """Render viewpoints (N, 3) of (theta, phi, gamma) in degrees / scene units (`normals`:
        as `render_c2w`)."""
        vp = (viewpoints if isinstance(viewpoints, torch.Tensor)
              else torch.as_tensor(np.asarray(viewpoints, dtype=np.float64)))
        vp = vp.reshape(-1, 3)
        if grad is None:
            grad = vp.requires_grad
        with torch.set_grad_enabled(grad):
            c2w = viewpoint_to_c2w(vp[:, 0], vp[:, 1], vp[:, 2])
        return self.render_c2w(c2w, size, fov_deg, batch_size, background, intrinsics, grad, normals)
