"""numba kernels of the compiled NerfTree ray marcher; import them through `drwlc.nerf.march`.

`drwlc.nerf.march` points numba's on-disk cache outside the source tree before this module
is imported, compiles it once on a toy tree and falls back to torch when that fails. Each
kernel follows the torch path of `Renderer.render_rays` step by step (`drwlc.nerf.march`
states the semantics); the arithmetic is float64 on float32 / uint8 stored values, so the two
paths agree to float32 rounding.

Arguments travel as tuples (numba passes them as plain structs):

* the tree `tr` = `drwlc.nerf.march.TreeArrays` as a tuple:
  (occ_mask (Vc,) bool, occ_res (3,) int64, occ_min (3,), occ_voxel (3,),   # coarse occupancy
   brick_index (Vt,) int32, tree_res (3,) int64, tree_min (3,), tree_voxel (3,),  # tree grid
   density (V, 8) float32 (column SIGMA_SLOT), records (V, 32) uint8 (SH codes 0-26),
   sh_scale (27,), sh_offset (27,), subdiv, box (2, 3), record_bytes (V * 32,));
* the sampling `sp` = (step, near, pivot_threshold, per_pivot, dilate, max_pivots, terminate);
* a ray `ray` = (ox, oy, oz, dx, dy, dz), d unit;
* the work arrays `wk` of `drwlc.nerf.march.work_arrays` (nothing here allocates).

Helpers are inlined into the kernels at numba's IR level (numba compiles each function to its
own LLVM module, so a plain call is never inlined and copies the tuples at every sample), and
the kernels run without NRT reference counting, which cost ~100 ns an array passed a call.
"""

from __future__ import annotations

import math

import numpy as np

from drwlc.nerf.numba_cache import use_cache_dir

use_cache_dir()  # before the first @njit(cache=True), even when this module is imported directly

from llvmlite import ir  # noqa: E402
from numba import njit, types  # noqa: E402
from numba.core import cgutils  # noqa: E402
from numba.extending import intrinsic  # noqa: E402

RAW_SIGMA_MAX = 12.0  # drwlc.nerf.field.RAW_SIGMA_MAX
C0 = 0.28209479177387814  # drwlc.nerf.sh's real SH constants
C1 = 0.4886025119029199
C20, C21, C22, C23, C24 = (1.0925484305920792, -1.0925484305920792, 0.31539156525252005,
                           -1.0925484305920792, 0.5462742152960396)
SAFE_DIR = 1e-12  # drwlc.nerf.rays.intersect_aabb: |d| below this is replaced by +1e-12
SIGMA_SLOT = 7  # a vertex record is 32 bytes: 27 SH codes, 1 spare, the raw density (float32)
PREFETCH_AHEAD = 8  # a ray's first occupied coarse steps whose records are prefetched
TILE = 8          # whole views are marched in tiles of TILE x TILE pixels (cache locality)

# fastmath "contract" lets LLVM fuse multiply-adds (nothing else: infinities stay meaningful).
_opts = dict(cache=True, nogil=True, error_model="numpy", _nrt=False, fastmath={"contract"})
_inline = dict(_opts, inline="always")


# ---- prefetching ----------------------------------------------------------------------------
@intrinsic
def prefetch(typingctx, arr, index):
    """Ask the CPU to start loading the cache line of arr[index] (1-D arr): llvm.prefetch, a
    hint with no effect on results. Rays stall on cache misses of the vertex records; asking
    for the next occupied steps' lines ahead lets those loads overlap. (Prefetching whole
    bricks of likely pivots measured slower: the prefetches themselves stalled.)"""
    def codegen(context, builder, signature, args):
        aryty = signature.args[0]
        ary = context.make_array(aryty)(context, builder, args[0])
        ptr = cgutils.get_item_pointer(context, builder, aryty, ary, [args[1]], wraparound=False)
        i8p, i32 = ir.IntType(8).as_pointer(), ir.IntType(32)
        fn = cgutils.get_or_insert_function(builder.module, ir.FunctionType(ir.VoidType(), [i8p, i32, i32, i32]),
                                            "llvm.prefetch.p0")
        # (address, read, locality 3: keep in all cache levels, data cache)
        builder.call(fn, [builder.bitcast(ptr, i8p), ir.Constant(i32, 0), ir.Constant(i32, 3), ir.Constant(i32, 1)])
        return context.get_dummy_value()
    return types.void(arr, index), codegen


@njit(**_inline)
def prefetch_corners(v, tr):
    """Prefetch the records of the 8 corners v: 4 pairs along z, the first line of each (the
    CPU's adjacent-line prefetch brings the second, when a pair straddles two)."""
    rec = tr[14]
    width = tr[9].shape[1]
    for i in range(0, 8, 2):
        prefetch(rec, v[i] * width)


# ---- arithmetic ------------------------------------------------------------------------------
@intrinsic
def bits_to_float(typingctx, bits):
    """The float64 whose IEEE bits are the int64 `bits`."""
    def codegen(context, builder, signature, args):
        return builder.bitcast(args[0], ir.DoubleType())
    return types.float64(types.int64), codegen


@intrinsic
def float_to_bits(typingctx, x):
    """The IEEE bits of the float64 `x` as an int64."""
    def codegen(context, builder, signature, args):
        return builder.bitcast(args[0], ir.IntType(64))
    return types.int64(types.float64), codegen


LOG2E = 1.4426950408889634
LN2_HI = 0.6931471803691238   # ln 2 split in two (Cody-Waite), so that x - n ln 2 is exact
LN2_LO = 1.9082149292705877e-10
ROUNDER = 6755399441055744.0  # 1.5 x 2^52: adding it rounds a double to an integer in its low bits


@njit(**_inline)
def fast_exp(x):
    """exp(x) to 1e-8 relative (exp(-708) below -708): 2^n exp(r) with n = round(x / ln 2),
    |r| <= ln 2 / 2, and a degree-7 Taylor polynomial by Estrin's scheme. libm's exp is a call
    on the critical path of every sample (measured: 14 -> 8 ms a view without it); n comes
    from the 1.5 x 2^52 rounding trick, with no float-integer conversions."""
    x = min(max(x, -708.0), 709.0)
    t = x * LOG2E + ROUNDER
    n = t - ROUNDER
    r = (x - n * LN2_HI) - n * LN2_LO
    r2 = r * r
    p = ((1.0 + r) + r2 * (0.5 + r * (1.0 / 6.0))
         + (r2 * r2) * ((1.0 / 24.0 + r * (1.0 / 120.0)) + r2 * (1.0 / 720.0 + r * (1.0 / 5040.0))))
    return p * bits_to_float((float_to_bits(t) - float_to_bits(ROUNDER) + 1023) << 52)


# ---- geometry and lookups -----------------------------------------------------------------
@njit(**_inline)
def intersect_box(ray, box, near):
    """(t_in, t_out) of a ray against box (2, 3), t_in clamped at `near` (rays.intersect_aabb)."""
    t0 = -np.inf
    t1 = np.inf
    for a in range(3):
        da = ray[3 + a] if abs(ray[3 + a]) >= SAFE_DIR else SAFE_DIR
        inv = 1.0 / da
        ta = (box[0, a] - ray[a]) * inv
        tb = (box[1, a] - ray[a]) * inv
        t0 = max(t0, min(ta, tb))
        t1 = min(t1, max(ta, tb))
    return max(t0, near), t1


@njit(**_inline)
def grid_ray(ray, lo, vox):
    """A ray in a grid's units: (origin (x - lo) / voxel, direction / voxel) as 6 scalars, so
    that a point's grid coordinate is og + t dg (as sampling.valid_samples computes it)."""
    return ((ray[0] - lo[0]) / vox[0], (ray[1] - lo[1]) / vox[1], (ray[2] - lo[2]) / vox[2],
            ray[3] / vox[0], ray[4] / vox[1], ray[5] / vox[2])


@njit(**_inline)
def occupied(g0, g1, g2, tr):
    """Coarse occupancy at grid coordinates g, as OccupancyGrid.lookup_grid (truncated, clamped)."""
    mask, res = tr[0], tr[1]
    c0 = min(max(int(g0), 0), res[0] - 1)  # int(): truncation, as torch's .long()
    c1 = min(max(int(g1), 0), res[1] - 1)
    c2 = min(max(int(g2), 0), res[2] - 1)
    return mask[(c0 * res[1] + c1) * res[2] + c2]


@njit(**_inline)
def axis_cell(g, res, k):
    """One axis of NerfTree._locate at grid coordinate g: (clamped cell, inside, fine voxel,
    fraction, unclamped) where `unclamped` says the local coordinate needed no clamp (only
    then does the fraction move with the point, for gradients). Truncation stands in for
    floor: it differs only for negative g, which is outside anyway."""
    inside = g >= 0.0 and g < res
    ci = min(max(int(g), 0), res - 1)
    local = (g - ci) * k
    unclamped = 0.0 <= local <= k
    local = min(max(local, 0.0), float(k))
    f = min(int(local), k - 1)
    return ci, inside, f, local - f, unclamped


@njit(**_inline)
def locate(g0, g1, g2, tr):
    """At tree-grid coordinates g: (first pool vertex of the fine voxel, or -1 outside the
    bricks; fractions f0, f1, f2; d f_a / d g_a: subdiv, or 0 where clamped)."""
    bidx, res, k = tr[4], tr[5], tr[12]
    c0, in0, i0, f0, u0 = axis_cell(g0, res[0], k)
    c1, in1, i1, f1, u1 = axis_cell(g1, res[1], k)
    c2, in2, i2, f2, u2 = axis_cell(g2, res[2], k)
    brick = bidx[(c0 * res[1] + c1) * res[2] + c2]
    k1 = k + 1
    base = -1
    if in0 and in1 and in2 and brick >= 0:
        base = brick * k1 * k1 * k1 + (i0 * k1 + i1) * k1 + i2
    return base, f0, f1, f2, float(k) if u0 else 0.0, float(k) if u1 else 0.0, float(k) if u2 else 0.0


@njit(**_inline)
def corner_weights(f0, f1, f2):
    """Trilinear weights of the 8 corners, corner i = 4a + 2b + c (a: x side, b: y, c: z)."""
    e0, e1, e2 = 1.0 - f0, 1.0 - f1, 1.0 - f2
    return (e0 * e1 * e2, e0 * e1 * f2, e0 * f1 * e2, e0 * f1 * f2,
            f0 * e1 * e2, f0 * e1 * f2, f0 * f1 * e2, f0 * f1 * f2)


@njit(**_inline)
def corners(base, k1):
    """Pool indices of the 8 corners of the fine voxel at `base`: (a k1 + b) k1 + c."""
    kk = k1 * k1
    return (base, base + 1, base + k1, base + k1 + 1, base + kk, base + kk + 1, base + kk + k1, base + kk + k1 + 1)


@njit(**_inline)
def blend(w, a):
    """sum_i w_i a_i of two 8-tuples, as a tree (short dependency chains: the loads overlap)."""
    return ((w[0] * a[0] + w[1] * a[1]) + (w[2] * a[2] + w[3] * a[3])) + ((w[4] * a[4] + w[5] * a[5])
                                                                        + (w[6] * a[6] + w[7] * a[7]))


@njit(**_inline)
def raw_density(v, w, sigma):
    """Interpolated raw density at corners v with weights w."""
    return blend(w, (float(sigma[v[0], SIGMA_SLOT]), float(sigma[v[1], SIGMA_SLOT]), float(sigma[v[2], SIGMA_SLOT]),
                     float(sigma[v[3], SIGMA_SLOT]), float(sigma[v[4], SIGMA_SLOT]), float(sigma[v[5], SIGMA_SLOT]),
                     float(sigma[v[6], SIGMA_SLOT]), float(sigma[v[7], SIGMA_SLOT])))


@njit(**_inline)
def interpolate_codes(v, w, q, acc):
    """acc (32,) float32 = sum_i w_i x corner i's uint8 SH codes (V, 32), at corners v.

    One loop over the channels with the 8 corner rows as operands: LLVM vectorizes it (a loop
    that accumulates into acc corner by corner does not vectorize: acc might alias q).
    """
    r0, r1, r2, r3, r4, r5, r6, r7 = q[v[0]], q[v[1]], q[v[2]], q[v[3]], q[v[4]], q[v[5]], q[v[6]], q[v[7]]
    w0, w1, w2, w3 = np.float32(w[0]), np.float32(w[1]), np.float32(w[2]), np.float32(w[3])
    w4, w5, w6, w7 = np.float32(w[4]), np.float32(w[5]), np.float32(w[6]), np.float32(w[7])
    for c in range(q.shape[1]):  # a runtime trip count, so the loop is vectorized, not unrolled
        acc[c] = (((w0 * np.float32(r0[c]) + w1 * np.float32(r1[c]))
                   + (w2 * np.float32(r2[c]) + w3 * np.float32(r3[c])))
                  + ((w4 * np.float32(r4[c]) + w5 * np.float32(r5[c]))
                     + (w6 * np.float32(r6[c]) + w7 * np.float32(r7[c]))))


@njit(**_inline)
def density(g0, g1, g2, tr):
    """sigma at tree-grid coordinates g (0 outside the bricks), as NerfTree.density."""
    base, f0, f1, f2, _, _, _ = locate(g0, g1, g2, tr)
    if base < 0:
        return 0.0
    raw = raw_density(corners(base, tr[12] + 1), corner_weights(f0, f1, f2), tr[8])
    return fast_exp(min(raw, RAW_SIGMA_MAX))


# ---- colour -------------------------------------------------------------------------------
@njit(**_inline)
def sh_basis(ray, y):
    """Degree-2 real SH basis (9,) of the ray's direction into y (drwlc.nerf.sh.sh_basis)."""
    x, yy, z = ray[3], ray[4], ray[5]
    y[0] = C0
    y[1] = -C1 * yy
    y[2] = C1 * z
    y[3] = -C1 * x
    y[4] = C20 * x * yy
    y[5] = C21 * yy * z
    y[6] = C22 * (2.0 * z * z - x * x - yy * yy)
    y[7] = C23 * x * z
    y[8] = C24 * (x * x - yy * yy)


@njit(**_inline)
def ray_colour_basis(ray, tr, wk):
    """Per ray: ys (27,) = sh_scale x basis and yoff (3,) = sum_k sh_offset x basis, so that a
    logit is dot(interpolated uint8 codes, ys) + yoff (trilinear weights sum to 1)."""
    y, ys, yoff, scale, offset = wk[8], wk[6], wk[7], tr[10], tr[11]
    sh_basis(ray, y)
    for ch in range(3):
        s = 0.0
        for k in range(9):
            ys[9 * ch + k] = scale[9 * ch + k] * y[k]
            s += offset[9 * ch + k] * y[k]
        yoff[ch] = s


@njit(**_inline)
def logits(acc, ys, yoff):
    """The 3 colour logits of interpolated codes acc (32,): dot(acc, ys) + yoff per channel."""
    s0 = yoff[0]
    s1 = yoff[1]
    s2 = yoff[2]
    for k in range(9):
        s0 += acc[k] * ys[k]
        s1 += acc[9 + k] * ys[9 + k]
        s2 += acc[18 + k] * ys[18 + k]
    return s0, s1, s2


@njit(**_inline)
def sigmoid(x):
    return 1.0 / (1.0 + fast_exp(-x))


@njit(**_inline)
def logits32(acc, ys, yoff):
    """logits() in float32, as the torch path's sh_to_rgb (no float64 conversions: a fine
    sample's colour is the largest share of its instructions)."""
    s0 = np.float32(yoff[0])
    s1 = np.float32(yoff[1])
    s2 = np.float32(yoff[2])
    for k in range(9):
        s0 += acc[k] * ys[k]
        s1 += acc[9 + k] * ys[9 + k]
        s2 += acc[18 + k] * ys[18 + k]
    return float(s0), float(s1), float(s2)


@njit(**_inline)
def sigmoid3(x0, x1, x2):
    """Three sigmoids with one division: 1 / (1 + e^-x) for each, logits clamped to +-80."""
    a = 1.0 + fast_exp(-min(max(x0, -80.0), 80.0))
    b = 1.0 + fast_exp(-min(max(x1, -80.0), 80.0))
    c = 1.0 + fast_exp(-min(max(x2, -80.0), 80.0))
    inv = 1.0 / (a * b * c)
    return b * c * inv, a * c * inv, a * b * inv


@njit(**_inline)
def colour(v, w, tr, wk):
    """rgb at corners v with weights w: sigmoid of the SH logits (sh.sh_to_rgb)."""
    acc = wk[5]
    interpolate_codes(v, w, tr[9], acc)
    s0, s1, s2 = logits32(acc, wk[6], wk[7])
    return sigmoid3(s0, s1, s2)


# ---- sample selection (coarse + pivots) -----------------------------------------------------
@njit(**_inline)
def select_samples(ray, t_lo, t_hi, tr, sp, wk):
    """Valid (coarse) sampling and pivot selection of one ray: (t_in, n, n_coarse).

    Fills wk[1][k] (step k occupied) and wk[2][k] (interval k refined) for the n steps looked
    at (n = 0: the ray misses). The coarse pass stops once transmittance falls below the
    termination threshold (weights after it cannot pass the pivot threshold) but still looks
    `dilate` steps further, so a dilated pivot neighbour is refined as on the torch path.
    """
    step, near, thr, dilate, max_piv = sp[0], sp[1], sp[2], int(sp[4]), int(sp[5])
    wbuf, keep, sel = wk[0], wk[1], wk[2]
    t_in, t_out = intersect_box(ray, tr[13], near)
    t_in = max(t_in, t_lo)
    t_out = min(t_out, t_hi)
    if not t_out > t_in:
        return t_in, 0, 0
    n = min(max(int(math.ceil((t_out - t_in) / step)), 1), wbuf.shape[0])
    stop = min(sp[6], thr)
    oc = grid_ray(ray, tr[2], tr[3])  # the occupancy grid's units
    tg = grid_ray(ray, tr[6], tr[7])  # the tree grid's units
    bases, fracs, k1 = wk[9], wk[10], tr[12] + 1
    trans = 1.0
    n_coarse = 0
    n_pivots = 0
    last = n    # steps to look at; shrinks once the ray is opaque
    scan = 0    # steps scanned (occupancy and brick position), ahead of the weights
    ahead = 0   # occupied steps scanned but not yet weighed
    for k in range(n):
        if k >= last:
            break
        # Scan ahead until PREFETCH_AHEAD occupied steps wait, prefetching their records, so
        # that the density loads below overlap instead of stalling one after the other.
        while scan < last and (scan <= k or ahead < PREFETCH_AHEAD):
            t = t_in + (scan + 0.5) * step
            occ = occupied(oc[0] + t * oc[3], oc[1] + t * oc[4], oc[2] + t * oc[5], tr)
            keep[scan] = occ
            wbuf[scan] = 0.0
            if occ:
                base, f0, f1, f2, _, _, _ = locate(tg[0] + t * tg[3], tg[1] + t * tg[4], tg[2] + t * tg[5], tr)
                bases[scan] = base
                fracs[scan, 0], fracs[scan, 1], fracs[scan, 2] = f0, f1, f2
                if base >= 0:
                    prefetch_corners(corners(base, k1), tr)
                ahead += 1
            scan += 1
        if not keep[k]:
            continue
        ahead -= 1
        if trans < stop:
            continue  # opaque: only the occupancy of the next `dilate` steps is still needed
        base = bases[k]
        sigma = 0.0
        if base >= 0:
            raw = raw_density(corners(base, k1), corner_weights(fracs[k, 0], fracs[k, 1], fracs[k, 2]), tr[8])
            sigma = fast_exp(min(raw, RAW_SIGMA_MAX))
        e = fast_exp(-sigma * step)
        wt = trans * (1.0 - e)
        if wt > thr:
            n_pivots += 1
        wbuf[k] = wt
        trans *= e
        n_coarse += 1
        if trans < stop:
            last = min(n, k + 1 + dilate)
    n = min(last, scan)
    # Pivots: weight above the threshold, and among the `max_piv` heaviest of the ray.
    kth = -np.inf
    if 0 < max_piv < n_pivots:
        kth = kth_largest(wbuf, n, max_piv, wk[3])
    for k in range(n):
        sel[k] = False
    if n_pivots == 0:
        return t_in, n, n_coarse
    for k in range(n):
        if wbuf[k] > thr and wbuf[k] >= kth:
            for j in range(max(0, k - dilate), min(n, k + dilate + 1)):
                sel[j] = keep[j]
    return t_in, n, n_coarse


@njit(**_inline)
def kth_largest(values, n, kk, top):
    """The kk-th largest of values[:n] (kk small: an insertion list `top` of kk entries)."""
    for i in range(kk):
        top[i] = -np.inf
    for i in range(n):
        v = values[i]
        if v > top[kk - 1]:
            j = kk - 1
            while j > 0 and top[j - 1] < v:
                top[j] = top[j - 1]
                j -= 1
            top[j] = v
    return top[kk - 1]


# ---- forward --------------------------------------------------------------------------------
@njit(**_inline)
def march_ray(ray, t_lo, t_hi, bg, tr, sp, wk):
    """Render one ray: (r, g, b, alpha, sum of w t, n_coarse, n_fine)."""
    t_in, n, n_coarse = select_samples(ray, t_lo, t_hi, tr, sp, wk)
    step, per, etr = sp[0], int(sp[3]), sp[6]
    sub = step / per
    sel, k1 = wk[2], tr[12] + 1
    tg = grid_ray(ray, tr[6], tr[7])
    if n > 0:  # (rays that miss need neither)
        ray_colour_basis(ray, tr, wk)
    trans = 1.0
    alpha = 0.0
    r = 0.0
    g = 0.0
    b = 0.0
    tsum = 0.0
    n_fine = 0
    for k in range(n):
        if not sel[k] or trans < etr:
            continue
        start = t_in + k * step
        for j in range(per):
            t = start + (j + 0.5) * sub
            base, f0, f1, f2, _, _, _ = locate(tg[0] + t * tg[3], tg[1] + t * tg[4], tg[2] + t * tg[5], tr)
            n_fine += 1
            if base < 0:
                continue  # no density: nothing to composite
            v, w = corners(base, k1), corner_weights(f0, f1, f2)
            e = fast_exp(-fast_exp(min(raw_density(v, w, tr[8]), RAW_SIGMA_MAX)) * sub)
            wt = trans * (1.0 - e)
            cr, cg, cb = colour(v, w, tr, wk)
            alpha += wt
            r += wt * cr
            g += wt * cg
            b += wt * cb
            tsum += wt * t
            trans *= e
            if trans < etr:
                break
    return (r + (1.0 - alpha) * bg[0], g + (1.0 - alpha) * bg[1], b + (1.0 - alpha) * bg[2],
            alpha, tsum, n_coarse, n_fine)


@njit(**_inline)
def depth_of(alpha, tsum, zscale):
    """Expected depth as the torch path: tsum / alpha where alpha > 1e-4, else 0; times zscale."""
    return tsum / max(alpha, 1e-4) * zscale if alpha > 1e-4 else 0.0


@njit(**_opts)
def render_rays(o, d, zscale, t_lo, t_hi, bg, tr, sp, wk, rgb, alpha, depth):
    """Rays o, d (R, 3) (unit d), zscale, t_lo, t_hi (R,) -> rgb (R, 3), alpha, depth (R,)
    filled in place; returns the (coarse, fine) sample counts."""
    nc = 0
    nf = 0
    for i in range(o.shape[0]):
        ray = (o[i, 0], o[i, 1], o[i, 2], d[i, 0], d[i, 1], d[i, 2])
        cr, cg, cb, a, tsum, c, f = march_ray(ray, t_lo[i], t_hi[i], bg, tr, sp, wk)
        rgb[i, 0], rgb[i, 1], rgb[i, 2] = cr, cg, cb
        alpha[i] = a
        depth[i] = depth_of(a, tsum, zscale[i])
        nc += c
        nf += f
    return nc, nf


@njit(**_opts)
def render_views(c2w, intr, bg, tr, sp, wk, rgb, alpha, depth):
    """Cameras c2w (N, 4, 4), intr = (fx, fy, cx, cy) -> rgb (N, H, W, 3), alpha, z-depth
    (N, H, W) in place; returns the (coarse, fine) sample counts. Rays as
    drwlc.nerf.rays.camera_rays: pixel centres at i + 0.5, the camera looking down -z, +y up."""
    fx, fy, cx, cy = intr[0], intr[1], intr[2], intr[3]
    h, wd = rgb.shape[1], rgb.shape[2]
    nc = 0
    nf = 0
    for n in range(c2w.shape[0]):
        m = c2w[n]
        # Tiles: neighbouring rays meet the same bricks, and a tile's bricks stay in cache
        # where a whole image row's would not.
        for ty in range(0, h, TILE):
            for tx in range(0, wd, TILE):
                for j in range(ty, min(ty + TILE, h)):
                    v = -(j + 0.5 - cy) / fy
                    for i in range(tx, min(tx + TILE, wd)):
                        u = (i + 0.5 - cx) / fx
                        norm = math.sqrt(u * u + v * v + 1.0)
                        ray = (m[0, 3], m[1, 3], m[2, 3],
                               (m[0, 0] * u + m[0, 1] * v - m[0, 2]) / norm,
                               (m[1, 0] * u + m[1, 1] * v - m[1, 2]) / norm,
                               (m[2, 0] * u + m[2, 1] * v - m[2, 2]) / norm)
                        cr, cg, cb, a, tsum, c, f = march_ray(ray, -np.inf, np.inf, bg, tr, sp, wk)
                        rgb[n, j, i, 0], rgb[n, j, i, 1], rgb[n, j, i, 2] = cr, cg, cb
                        alpha[n, j, i] = a
                        depth[n, j, i] = depth_of(a, tsum, 1.0 / norm)
                        nc += c
                        nf += f
    return nc, nf


# ---- forward-mode pose Jacobian -------------------------------------------------------------
@njit(**_inline)
def sh_basis_grad(ray, dy):
    """d basis / d direction (9, 3) of the ray's direction into dy."""
    x, y, z = ray[3], ray[4], ray[5]
    dy[:, :] = 0.0
    dy[1, 1] = -C1
    dy[2, 2] = C1
    dy[3, 0] = -C1
    dy[4, 0] = C20 * y
    dy[4, 1] = C20 * x
    dy[5, 1] = C21 * z
    dy[5, 2] = C21 * y
    dy[6, 0] = -2.0 * C22 * x
    dy[6, 1] = -2.0 * C22 * y
    dy[6, 2] = 4.0 * C22 * z
    dy[7, 0] = C23 * z
    dy[7, 2] = C23 * x
    dy[8, 0] = 2.0 * C24 * x
    dy[8, 1] = -2.0 * C24 * y


@njit(**_inline)
def ray_colour_grad(ray, tr, wk, jw):
    """Per ray: dys[a] (32,) = sh_scale x d basis / d direction_a and dyoff[a] (3,) the offsets'
    share, so that d logit / d direction_a = logits(codes, dys[a], dyoff[a])."""
    dy, dys, dyoff, scale, offset = jw[0], jw[1], jw[2], tr[10], tr[11]
    sh_basis_grad(ray, dy)
    for a in range(3):
        for ch in range(3):
            s = 0.0
            for k in range(9):
                dys[a, 9 * ch + k] = scale[9 * ch + k] * dy[k, a]
                s += offset[9 * ch + k] * dy[k, a]
            dyoff[a, ch] = s


@njit(**_inline)
def weight_grads(f0, f1, f2):
    """d (trilinear weights) / d f_a for a = 0, 1, 2: three 8-tuples in corner_weights' order."""
    e0, e1, e2 = 1.0 - f0, 1.0 - f1, 1.0 - f2
    d0 = (-e1 * e2, -e1 * f2, -f1 * e2, -f1 * f2, e1 * e2, e1 * f2, f1 * e2, f1 * f2)
    d1 = (-e0 * e2, -e0 * f2, e0 * e2, e0 * f2, -f0 * e2, -f0 * f2, f0 * e2, f0 * f2)
    d2 = (-e0 * e1, e0 * e1, -e0 * f1, e0 * f1, -f0 * e1, f0 * e1, -f0 * f1, f0 * f1)
    return d0, d1, d2


@njit(**_inline)
def sample_jacobian(v, f0, f1, f2, dfrac, dd, tr, wk, jw):
    """sigma and colour at corners v with fractions f, and their derivatives with respect to
    the P pose parameters given dfrac = d f / d p (3, P) and dd = d direction / d p (3, P):
    returns (sigma, r, g, b) and fills jw[3] = d sigma / d p (P,), jw[4] = d rgb / d p (3, P).

    As torch autograd of NerfTree.query + sh_to_rgb: through the trilinear weights, the
    clamped exp of the raw density and the SH basis of the direction.
    """
    q, sig, acc, ys, yoff = tr[9], tr[8], wk[5], wk[6], wk[7]
    dys, dyoff, dsig, drgb, dacc, dlog = jw[1], jw[2], jw[3], jw[4], jw[5], jw[6]
    w = corner_weights(f0, f1, f2)
    w0, w1, w2 = weight_grads(f0, f1, f2)
    s = (float(sig[v[0], SIGMA_SLOT]), float(sig[v[1], SIGMA_SLOT]), float(sig[v[2], SIGMA_SLOT]),
         float(sig[v[3], SIGMA_SLOT]), float(sig[v[4], SIGMA_SLOT]), float(sig[v[5], SIGMA_SLOT]),
         float(sig[v[6], SIGMA_SLOT]), float(sig[v[7], SIGMA_SLOT]))
    raw = blend(w, s)
    dr0, dr1, dr2 = blend(w0, s), blend(w1, s), blend(w2, s)
    sigma = fast_exp(min(raw, RAW_SIGMA_MAX))
    live = sigma if raw <= RAW_SIGMA_MAX else 0.0  # the clamp passes no gradient above it
    # Interpolated codes and their derivatives along each fraction (the same blend).
    interpolate_codes(v, w, q, acc)
    interpolate_codes(v, w0, q, dacc[0])
    interpolate_codes(v, w1, q, dacc[1])
    interpolate_codes(v, w2, q, dacc[2])
    lg = logits(acc, ys, yoff)
    zero = (0.0, 0.0, 0.0)
    for a in range(3):
        # d logits / d f_a, and d logits / d direction_a (dys, dyoff: the scaled basis' gradient).
        l0, l1, l2 = logits(dacc[a], ys, zero)
        dlog[0, a], dlog[1, a], dlog[2, a] = l0, l1, l2
        m0, m1, m2 = logits(acc, dys[a], dyoff[a])
        dlog[0, 3 + a], dlog[1, 3 + a], dlog[2, 3 + a] = m0, m1, m2
    c0, c1, c2 = sigmoid(lg[0]), sigmoid(lg[1]), sigmoid(lg[2])
    for p in range(dfrac.shape[1]):
        df0, df1, df2 = dfrac[0, p], dfrac[1, p], dfrac[2, p]
        dsig[p] = live * (dr0 * df0 + dr1 * df1 + dr2 * df2)
        for ch in range(3):
            dl = (dlog[ch, 0] * df0 + dlog[ch, 1] * df1 + dlog[ch, 2] * df2
                  + dlog[ch, 3] * dd[0, p] + dlog[ch, 4] * dd[1, p] + dlog[ch, 5] * dd[2, p])
            col = c0 if ch == 0 else (c1 if ch == 1 else c2)
            drgb[ch, p] = col * (1.0 - col) * dl
    return sigma, c0, c1, c2


@njit(**_inline)
def jacobian_ray(ray, do, dd, bg, tr, sp, wk, jw, j_rgb, j_alpha):
    """One ray's (r, g, b, alpha), with J_rgb (3, P) and J_alpha (P,) filled in place.

    The samples (coarse, pivots, fine t's) are the forward pass's and held fixed; the
    derivative flows through x_i = o + t_i d (trilinear interpolation, density activation,
    SH basis of d) and the compositing, as torch autograd does on the torch path.
    """
    t_in, n, _ = select_samples(ray, -np.inf, np.inf, tr, sp, wk)
    step, per, etr = sp[0], int(sp[3]), sp[6]
    sub = step / per
    sel, k1, tvox = wk[2], tr[12] + 1, tr[7]
    dfrac, dsig, drgb, dcum = jw[7], jw[3], jw[4], jw[9]
    P = do.shape[1]
    tg = grid_ray(ray, tr[6], tr[7])
    if n > 0:
        ray_colour_basis(ray, tr, wk)
        ray_colour_grad(ray, tr, wk, jw)
    trans = 1.0
    alpha = 0.0
    r = 0.0
    gg = 0.0
    b = 0.0
    j_rgb[:, :] = 0.0
    j_alpha[:] = 0.0
    dcum[:] = 0.0  # d (sum of tau over the samples before this one) / d p
    for k in range(n):
        if not sel[k] or trans < etr:
            continue
        start = t_in + k * step
        for jj in range(per):
            t = start + (jj + 0.5) * sub
            base, f0, f1, f2, u0, u1, u2 = locate(tg[0] + t * tg[3], tg[1] + t * tg[4], tg[2] + t * tg[5], tr)
            if base < 0:
                continue  # sigma = 0 and no derivative: contributes nothing
            for p in range(P):
                # d f_a / d p = (subdiv / voxel_a) d x_a / d p, with d x / d p = dO + t dD.
                dfrac[0, p] = u0 / tvox[0] * (do[0, p] + t * dd[0, p])
                dfrac[1, p] = u1 / tvox[1] * (do[1, p] + t * dd[1, p])
                dfrac[2, p] = u2 / tvox[2] * (do[2, p] + t * dd[2, p])
            sigma, cr, cg, cb = sample_jacobian(corners(base, k1), f0, f1, f2, dfrac, dd, tr, wk, jw)
            e = fast_exp(-sigma * sub)
            a_i = 1.0 - e
            wt = trans * a_i
            alpha += wt
            r += wt * cr
            gg += wt * cg
            b += wt * cb
            for p in range(P):
                dtau = dsig[p] * sub
                # w = T a with T = exp(-sum_{j<i} tau_j) and a = 1 - exp(-tau_i).
                dw = trans * (e * dtau - dcum[p] * a_i)
                j_alpha[p] += dw
                j_rgb[0, p] += dw * cr + wt * drgb[0, p]
                j_rgb[1, p] += dw * cg + wt * drgb[1, p]
                j_rgb[2, p] += dw * cb + wt * drgb[2, p]
                dcum[p] += dtau
            trans *= e
            if trans < etr:
                break
    for ch in range(3):
        for p in range(P):
            j_rgb[ch, p] -= j_alpha[p] * bg[ch]  # the background term (1 - alpha) bg
    return r + (1.0 - alpha) * bg[0], gg + (1.0 - alpha) * bg[1], b + (1.0 - alpha) * bg[2], alpha


@njit(**_opts)
def render_jacobian(o, d, do, dd, bg, tr, sp, wk, jw, rgb, alpha, j_rgb, j_alpha):
    """Rays o, d (R, 3) and their derivatives dO, dD (R, 3, P) -> rgb (R, 3), alpha (R,),
    J_rgb (R, 3, P), J_alpha (R, P) filled in place (jw: march.jacobian_work_arrays)."""
    for i in range(o.shape[0]):
        ray = (o[i, 0], o[i, 1], o[i, 2], d[i, 0], d[i, 1], d[i, 2])
        cr, cg, cb, a = jacobian_ray(ray, do[i], dd[i], bg, tr, sp, wk, jw, j_rgb[i], j_alpha[i])
        rgb[i, 0], rgb[i, 1], rgb[i, 2] = cr, cg, cb
        alpha[i] = a
