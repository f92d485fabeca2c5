"""The compiled NerfTree ray marcher: one numba kernel a ray, no torch ops on the way.

`drwlc.nerf.render.Renderer` takes this path by itself when no gradient is needed and the
field is a `NerfTree` (`render_c2w`, `render_viewpoints`, `render_rays`); the torch path
stays for gradients and for the network. The semantics are the torch path's, step by step:

* coarse samples every `step` along the unit ray from the box entry max(entry, near) (and
  t_lo / t_hi when given), at t_in + (k + 0.5) step, kept where the coarse occupancy is
  occupied; coarse weights from the tree's density;
* pivots: coarse intervals of weight > pivot_threshold, the `max_pivots` heaviest of a ray,
  dilated by `dilate` occupied neighbours; `per_pivot` fine samples at
  t_in + k step + (j + 0.5) step / per_pivot in each selected interval k;
* fine density and degree-2 SH colour, composited (T_i (1 - exp(-sigma_i delta))) onto the
  background; depth = (sum w t / alpha) x zscale where alpha > 1e-4.

One addition: early ray termination. A ray stops once its transmittance falls below
`TERMINATE_TRANSMITTANCE` (the coarse pass too, but it still looks `dilate` occupied steps
further, so pivots are exactly the torch path's); what is dropped weighs less than that.
Whole views start each ray at the box entry instead of the torch path's splatted
`ray_bounds` (occupancy skipping makes the bounds unnecessary), so they can differ from
`Renderer.render_c2w`'s torch path only where the bounds moved the first coarse sample.

Entry points (all numpy / torch in, torch float32 out, no autograd):

* `render_rays(arrays, sampling, o (R, 3), d (R, 3), bg (3,), zscale, t_lo, t_hi)`;
* `render_views(arrays, sampling, c2w (N, 4, 4), intrinsics, bg)`: rays generated in the
  kernel with drwlc.nerf.rays' pixel convention (centre at i + 0.5, OpenGL camera);
* `render_jacobian(arrays, sampling, o, d, dO (R, 3, P), dD (R, 3, P), bg)`: rgb (R, 3),
  alpha (R,) and their forward-mode Jacobians J_rgb (R, 3, P), J_alpha (R, P) with respect
  to P pose parameters (samples chosen by the forward pass and held fixed), for refinement.

`available()` compiles the kernels on first use (cached on disk, outside the source tree:
`NUMBA_CACHE_DIR`, default ~/.cache/drwlc/numba) and says whether they can run; when numba is
missing, compilation fails or `DRWLC_NO_COMPILE=1` is set, it returns False and warns once,
in one line naming the reason, and the renderer uses the torch path.
"""

from __future__ import annotations

import math
import os
import warnings
from typing import NamedTuple

import numpy as np
import torch

from drwlc.nerf.numba_cache import use_cache_dir

TERMINATE_TRANSMITTANCE = 1e-4  # a ray stops once less than this much light gets through
# The Jacobian kernel marches further: past a surface T is tiny but d T / d pose is not (it
# scales with the density gradient), and 1e-4 left errors of ~1e-3 of J's scale.
JACOBIAN_TERMINATE_TRANSMITTANCE = 1e-6
RECORD_BYTES = 32  # a vertex: 27 SH codes, 1 spare byte, float32 raw density (vertex_records)
SH_WIDTH = RECORD_BYTES  # interpolation runs over whole records; entries 27-31 are never used
DISABLE_ENV = "DRWLC_NO_COMPILE"

_kernels = None       # the compiled module once it loaded and ran
_failure: str | None = None  # why it could not, once it tried
_warned = False


class TreeArrays(NamedTuple):
    """What the kernels read of a NerfTree and the occupancy grid it is marched with.

    `occ_mask` (Vc,) bool, flat (ix * ny + iy) * nz + iz, with `occ_res` (3,), `occ_min` (3,),
    `occ_voxel` (3,) decides where coarse samples go; `brick_index` (Vt,) int32 (-1: empty)
    over the tree's own grid (`tree_res`, `tree_min`, `tree_voxel`); `records` (V, 32) uint8
    holds each of the bricks' (subdiv + 1)^3 vertices (vertex_records: 27 SH codes and the raw
    density), `density` (V, 8) float32 is the same memory (column 7: the raw density) and
    `record_bytes` (V * 32,) too, flat; the SH coefficients are sh_offset + code x sh_scale
    (27,); `box` (2, 3) is the marched box (the occupancy grid's).
    """

    occ_mask: np.ndarray
    occ_res: np.ndarray
    occ_min: np.ndarray
    occ_voxel: np.ndarray
    brick_index: np.ndarray
    tree_res: np.ndarray
    tree_min: np.ndarray
    tree_voxel: np.ndarray
    density: np.ndarray
    records: np.ndarray
    sh_scale: np.ndarray
    sh_offset: np.ndarray
    subdiv: int
    box: np.ndarray
    record_bytes: np.ndarray

    @classmethod
    def of(cls, tree, occupancy=None) -> "TreeArrays":
        """numpy views of `tree` (a NerfTree) marched with `occupancy` (default its own)."""
        grid = tree.occupancy
        records = vertex_records(tree.sigma_pool.cpu().numpy(), tree.sh_codes.cpu().numpy())
        t = cls(None, None, None, None,
                np.ascontiguousarray(tree.brick_index.cpu().numpy(), dtype=np.int32),
                np.asarray(grid.res, dtype=np.int64), _f64(grid.aabb[0]), _f64(grid.voxel),
                records.view(np.float32), records, _f64(tree.sh_scale), _f64(tree.sh_offset), int(tree.subdiv),
                None, records.reshape(-1))
        return t.with_occupancy(grid if occupancy is None else occupancy)

    def with_occupancy(self, occ) -> "TreeArrays":
        """The same tree marched with occupancy grid `occ` (zero-copy views of its mask)."""
        if occ is None:
            return self
        mask = np.ascontiguousarray(occ.mask.reshape(-1).cpu().numpy(), dtype=np.bool_)
        return self._replace(occ_mask=mask, occ_res=np.asarray(occ.res, dtype=np.int64), occ_min=_f64(occ.aabb[0]),
                             occ_voxel=_f64(occ.voxel), box=_f64(occ.aabb))

    def max_steps(self, step: float) -> int:
        """Most coarse steps a ray can take through the box (its diagonal / step, rounded up)."""
        diag = float(np.linalg.norm(self.box[1] - self.box[0]))
        return int(math.ceil(diag / step)) + 2


def vertex_records(sigma: np.ndarray, codes: np.ndarray) -> np.ndarray:
    """One 32-byte record a vertex (V, 32) uint8: its 27 SH codes, a spare byte and its raw
    density as float32 in bytes 28-31 (float32 column 7 of the same memory viewed (V, 8)).

    One pool instead of two: a fine sample's density and colour come from the same cache lines,
    and the coarse pass's density lookups bring in the lines the fine pass then reads."""
    out = np.zeros((codes.shape[0], RECORD_BYTES), np.uint8)
    out[:, :codes.shape[1]] = codes
    out.view(np.float32)[:, RECORD_BYTES // 4 - 1] = sigma
    return out


def _load_kernels():
    """Import numba and the kernels (cache outside the source tree), run them once on a toy tree."""
    use_cache_dir()
    from drwlc.nerf import march_kernels as k

    _smoke_test(k)
    return k


def available() -> bool:
    """Whether the compiled kernels can run (compiling them on first use); warns once if not."""
    global _kernels, _failure
    if os.environ.get(DISABLE_ENV, "") not in ("", "0"):
        _warn_once(f"{DISABLE_ENV}={os.environ[DISABLE_ENV]} is set")
        return False
    if _kernels is None and _failure is None:
        try:
            _kernels = _load_kernels()
        except ImportError as e:
            _failure = f"numba is not importable ({e})"
        except Exception as e:  # noqa: BLE001 - any compile or run failure means: use torch
            _failure = f"compilation failed ({type(e).__name__}: {str(e).splitlines()[0] if str(e) else ''})"
    if _kernels is None:
        _warn_once(_failure)
        return False
    return True


def compile_in_background():
    """Compile the kernels into numba's on-disk cache in another process (a `subprocess.Popen`;
    None when compiling is disabled or already done here), so a stage whose own work keeps one
    core busy (nerf_fit's single-threaded fit) pays nothing for the compilation, which takes about
    a minute in a fresh clone: `wait()` on it before the first render, which then loads the cache."""
    if _kernels is not None or os.environ.get(DISABLE_ENV, "") not in ("", "0"):
        return None
    import subprocess
    import sys

    use_cache_dir()  # the child inherits NUMBA_CACHE_DIR: the same cache
    code = "import sys; from drwlc.nerf import march; sys.exit(0 if march.available() else 1)"
    return subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)


def _warn_once(reason: str) -> None:
    """One line on stderr (warn_explicit with no source file, so no source line follows)."""
    global _warned
    if not _warned:
        _warned = True
        warnings.warn_explicit(f"compiled NerfTree renderer off, using the torch path: {reason}",
                               RuntimeWarning, "drwlc.nerf.march", 1)


def _reset() -> None:
    """Forget the compile attempt and the warning (tests)."""
    global _kernels, _failure, _warned
    _kernels, _failure, _warned = None, None, False


def _smoke_test(k) -> None:
    """Compile every kernel on a one-brick tree, so failures show here and not mid-render."""
    z3 = np.zeros(3)
    one = np.ones(3, dtype=np.int64)
    tr = tuple(TreeArrays(np.ones(1, np.bool_), one, z3, np.ones(3), np.zeros(1, np.int32), one, z3, np.ones(3),
                          np.zeros((8, 8), np.float32), np.zeros((8, RECORD_BYTES), np.uint8), np.ones(27),
                          z3.repeat(9), 1, np.array([[0.0, 0.0, 0.0], [1.0, 1.0, 1.0]]),
                          np.zeros(8 * RECORD_BYTES, np.uint8)))
    sp = (0.5, 0.0, 1e-3, 2.0, 1.0, 3.0, TERMINATE_TRANSMITTANCE)
    work = work_arrays(8, 3)
    o, d = np.array([[0.5, 0.5, -1.0]]), np.array([[0.0, 0.0, 1.0]])
    out = (np.zeros((1, 3), np.float32), np.zeros(1, np.float32), np.zeros(1, np.float32))
    k.render_rays(o, d, np.ones(1), np.full(1, -np.inf), np.full(1, np.inf), np.ones(3), tr, sp, work, *out)
    c2w = np.eye(4)[None].copy()
    c2w[0, 2, 3] = 2.0
    outv = (np.zeros((1, 2, 2, 3), np.float32), np.zeros((1, 2, 2), np.float32), np.zeros((1, 2, 2), np.float32))
    k.render_views(c2w, np.array([2.0, 2.0, 1.0, 1.0]), np.ones(3), tr, sp, work, *outv)
    p = 2
    k.render_jacobian(o, d, np.zeros((1, 3, p)), np.zeros((1, 3, p)), np.ones(3), tr, sp, work,
                      jacobian_work_arrays(p), np.zeros((1, 3)), np.zeros(1), np.zeros((1, 3, p)), np.zeros((1, p)))


# ---- entry points -----------------------------------------------------------------------
def work_arrays(max_steps: int, max_pivots: int) -> tuple:
    """The kernels' work arrays (they allocate nothing): coarse weights, occupied and refined
    flags (max_steps,), the heaviest pivots (max_pivots,), one unused (8,), interpolated SH
    codes (32,) float32, a ray's scaled SH basis (32,) float32 and offset logits (3,), the SH
    basis (9,), and each coarse step's fine voxel (max_steps,) and fractions (max_steps, 3)."""
    m = int(max_steps)
    return (np.zeros(m), np.zeros(m, np.bool_), np.zeros(m, np.bool_), np.zeros(max(1, int(max_pivots))),
            np.zeros(8), np.zeros(SH_WIDTH, np.float32), np.zeros(SH_WIDTH, np.float32), np.zeros(3), np.zeros(9),
            np.zeros(m, np.int64), np.zeros((m, 3)))


def jacobian_work_arrays(p: int) -> tuple:
    """The Jacobian kernel's extra work arrays for P parameters (march_kernels.sample_jacobian):
    d basis / d direction (9, 3), its scaled form (3, 32) float32 and offset share (3, 3) per
    axis, d sigma (P,), d rgb (3, P), d codes / d fraction (3, 32) float32, d logits (3, 6),
    d fraction / d p (3, P), one unused (3,), d tau before the sample (P,)."""
    return (np.zeros((9, 3)), np.zeros((3, SH_WIDTH), np.float32), np.zeros((3, 3)), np.zeros(p), np.zeros((3, p)),
            np.zeros((3, SH_WIDTH), np.float32), np.zeros((3, 6)), np.zeros((3, p)), np.zeros(3), np.zeros(p))


def _params(sampling, terminate: float | None = None) -> tuple:
    """The sampling as the kernels' float tuple (step, near, threshold, per, dilate, max, etr)."""
    s = sampling
    etr = TERMINATE_TRANSMITTANCE if terminate is None else terminate
    return (float(s.step), float(s.near), float(s.pivot_threshold), float(s.per_pivot), float(s.dilate),
            float(s.max_pivots), float(etr))


def _work(arrays: TreeArrays, sampling) -> tuple:
    return work_arrays(arrays.max_steps(sampling.step), sampling.max_pivots)


def _f64(x) -> np.ndarray:
    a = x.detach().cpu().numpy() if isinstance(x, torch.Tensor) else np.asarray(x)
    return np.ascontiguousarray(a, dtype=np.float64)


def _bg(bg) -> np.ndarray:
    """A background colour (3,) from one grey value or three."""
    b = _f64(bg).reshape(-1)
    return np.repeat(b, 3) if b.size == 1 else np.ascontiguousarray(b[:3])


def render_rays(arrays: TreeArrays, sampling, o, d, bg, zscale=None, t_lo=None, t_hi=None) -> dict:
    """Rays o, d (R, 3) (unit d) -> {"rgb" (R, 3), "alpha" (R,), "depth" (R,), "n_coarse",
    "n_fine"} as Renderer.render_rays (depth is z-depth when `zscale` (R,) is given)."""
    o, d = _f64(o).reshape(-1, 3), _f64(d).reshape(-1, 3)
    n = o.shape[0]
    zs = np.ones(n) if zscale is None else _f64(zscale).reshape(n)
    lo = np.full(n, -np.inf) if t_lo is None else _f64(t_lo).reshape(n)
    hi = np.full(n, np.inf) if t_hi is None else _f64(t_hi).reshape(n)
    rgb, alpha, depth = np.zeros((n, 3), np.float32), np.zeros(n, np.float32), np.zeros(n, np.float32)
    nc, nf = _kernels.render_rays(o, d, zs, lo, hi, _bg(bg), tuple(arrays), _params(sampling),
                                  _work(arrays, sampling), rgb, alpha, depth)
    return {"rgb": torch.from_numpy(rgb), "alpha": torch.from_numpy(alpha), "depth": torch.from_numpy(depth),
            "n_coarse": int(nc), "n_fine": int(nf)}


def render_views(arrays: TreeArrays, sampling, c2w, intrinsics, bg):
    """Cameras c2w (N, 4, 4) -> rgb (N, H, W, 3), alpha (N, H, W), z-depth (N, H, W) and the
    (coarse, fine) sample counts. `intrinsics` is a drwlc.nerf.rays.Intrinsics."""
    # Rounded to float32 first, as the torch path does, so both see the same cameras.
    c2w = _f64(torch.as_tensor(np.asarray(c2w) if not isinstance(c2w, torch.Tensor) else c2w.detach())
               .to(torch.float32)).reshape(-1, 4, 4)
    n, h, w = c2w.shape[0], intrinsics.height, intrinsics.width
    intr = np.array([intrinsics.fx, intrinsics.fy, intrinsics.cx, intrinsics.cy], dtype=np.float64)
    rgb = np.zeros((n, h, w, 3), np.float32)
    alpha, depth = np.zeros((n, h, w), np.float32), np.zeros((n, h, w), np.float32)
    nc, nf = _kernels.render_views(c2w, intr, _bg(bg), tuple(arrays), _params(sampling), _work(arrays, sampling),
                                   rgb, alpha, depth)
    return torch.from_numpy(rgb), torch.from_numpy(alpha), torch.from_numpy(depth), (int(nc), int(nf))


def render_jacobian(arrays: TreeArrays, sampling, o, d, dO, dD, bg):
    """Rays o, d (R, 3) (unit d) and their derivatives dO, dD (R, 3, P) with respect to P pose
    parameters -> rgb (R, 3), alpha (R,), J_rgb (R, 3, P), J_alpha (R, P) (float32 tensors)."""
    o, d = _f64(o).reshape(-1, 3), _f64(d).reshape(-1, 3)
    n = o.shape[0]
    dO, dD = _f64(dO), _f64(dD)
    p = dO.shape[-1]
    dO, dD = dO.reshape(n, 3, p), dD.reshape(n, 3, p)
    rgb, alpha = np.zeros((n, 3)), np.zeros(n)
    j_rgb, j_alpha = np.zeros((n, 3, p)), np.zeros((n, p))
    _kernels.render_jacobian(o, d, dO, dD, _bg(bg), tuple(arrays), _params(sampling, JACOBIAN_TERMINATE_TRANSMITTANCE),
                             _work(arrays, sampling), jacobian_work_arrays(p), rgb, alpha, j_rgb, j_alpha)
    f32 = lambda a: torch.from_numpy(a.astype(np.float32))  # noqa: E731
    return f32(rgb), f32(alpha), f32(j_rgb), f32(j_alpha)
