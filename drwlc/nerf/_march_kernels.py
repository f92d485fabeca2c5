"""numba kernels of the compiled NerfTree ray marcher (imported only by `drwlc.nerf.march`).

Import this module only through `drwlc.nerf.march`, which points numba's on-disk cache
outside the source tree first and falls back to torch when compilation fails.

Every kernel follows the torch path of `drwlc.nerf.render.Renderer.render_rays` step by step
(see `drwlc.nerf.march` for the semantics); the arithmetic is float64, the stored arrays
float32, so the two agree to float32 rounding.

The tree travels as one tuple `tr` (see `drwlc.nerf.march.TreeArrays`):

    (omask (Vc,) bool, ores (3,) int64, oa0 (3,) f64, ovox (3,) f64,    # coarse occupancy
     bidx (Vt,) int64, tres (3,) int64, ta0 (3,) f64, tvox (3,) f64,    # the tree's own grid
     sigma (V,) f32, sh (V, 27) f32, subdiv int64, box (2, 3) f64)      # pools, marching box

and the sampling as `sp = (step, near, pivot_threshold, per_pivot, dilate, max_pivots, etr)`.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

RAW_SIGMA_MAX = 12.0  # drwlc.nerf.field.RAW_SIGMA_MAX
SH_CH = 27
C0 = 0.28209479177387814
C1 = 0.4886025119029199
C20, C21, C22, C23, C24 = (1.0925484305920792, -1.0925484305920792, 0.31539156525252005,
                           -1.0925484305920792, 0.5462742152960396)
TILE = 8  # whole views are marched in tiles of TILE x TILE pixels
SAFE_INV = 1e-12  # drwlc.nerf.rays.intersect_aabb: |d| below this is replaced by +1e-12

# No NRT: nothing here allocates (march.py passes every work array in), and without it numba
# adds no reference counting to each array passed to a helper, which cost ~100 ns a sample.
_opts = dict(cache=True, nogil=True, error_model="numpy", _nrt=False)
# Helpers are inlined into the kernels at numba's IR level: numba compiles each function to
# its own LLVM module, so a plain call is never inlined and copies the tree tuple (12 array
# structs) on every sample.
_inline = dict(_opts, inline="always")


# ---- geometry ---------------------------------------------------------------------------
@njit(**_inline)
def intersect_box(o, d, box, near):
    """Entry and exit distances of a ray against `box` (2, 3), entry clamped at `near`."""
    t0 = -np.inf
    t1 = np.inf
    for a in range(3):
        da = d[a] if abs(d[a]) >= SAFE_INV else SAFE_INV
        inv = 1.0 / da
        ta = (box[0, a] - o[a]) * inv
        tb = (box[1, a] - o[a]) * inv
        t0 = max(t0, min(ta, tb))
        t1 = min(t1, max(ta, tb))
    return max(t0, near), t1


@njit(**_inline)
def sh_basis(d, out):
    """Degree-2 real SH basis (9,) of a unit direction (drwlc.nerf.sh.sh_basis) into `out`."""
    x, y, z = d[0], d[1], d[2]
    out[0] = C0
    out[1] = -C1 * y
    out[2] = C1 * z
    out[3] = -C1 * x
    out[4] = C20 * x * y
    out[5] = C21 * y * z
    out[6] = C22 * (2.0 * z * z - x * x - y * y)
    out[7] = C23 * x * z
    out[8] = C24 * (x * x - y * y)


@njit(**_inline)
def sh_basis_grad(d, out):
    """d basis / d direction (9, 3) into `out`."""
    x, y, z = d[0], d[1], d[2]
    out[:] = 0.0
    out[1, 1] = -C1
    out[2, 2] = C1
    out[3, 0] = -C1
    out[4, 0] = C20 * y
    out[4, 1] = C20 * x
    out[5, 1] = C21 * z
    out[5, 2] = C21 * y
    out[6, 0] = -2.0 * C22 * x
    out[6, 1] = -2.0 * C22 * y
    out[6, 2] = 4.0 * C22 * z
    out[7, 0] = C23 * z
    out[7, 2] = C23 * x
    out[8, 0] = 2.0 * C24 * x
    out[8, 1] = -2.0 * C24 * y


@njit(**_inline)
def occupied(x, tr):
    """Coarse occupancy at a point, as OccupancyGrid.lookup_grid (truncation, clamped cell)."""
    omask, ores, oa0, ovox = tr[0], tr[1], tr[2], tr[3]
    flat = 0
    for a in range(3):
        c = int((x[a] - oa0[a]) / ovox[a])  # truncation toward zero, as torch's .long()
        c = min(max(c, 0), ores[a] - 1)
        flat = flat * ores[a] + c
    return omask[flat]


@njit(**_inline)
def axis_cell(g, res, k):
    """One axis of NerfTree._locate for grid coordinate g: (clamped cell, inside, fine voxel,
    fraction, unclamped), where `unclamped` says the local coordinate needed no clamp."""
    c = math.floor(g)
    inside = 0.0 <= c < res
    ci = min(max(int(c), 0), res - 1)
    local = (g - ci) * k
    unclamped = 0.0 <= local <= k
    local = min(max(local, 0.0), float(k))
    fa = min(max(int(math.floor(local)), 0), k - 1)
    return ci, inside, fa, local - fa, unclamped


@njit(**_inline)
def locate(x, tr, frac, unclamped):
    """First pool vertex of the fine voxel holding `x` (-1 when outside any brick); the
    trilinear fractions (3,) into `frac`, and whether each axis is unclamped (for gradients)."""
    bidx, tres, ta0, tvox, k = tr[4], tr[5], tr[6], tr[7], tr[10]
    c0, in0, f0, frac[0], unclamped[0] = axis_cell((x[0] - ta0[0]) / tvox[0], tres[0], k)
    c1, in1, f1, frac[1], unclamped[1] = axis_cell((x[1] - ta0[1]) / tvox[1], tres[1], k)
    c2, in2, f2, frac[2], unclamped[2] = axis_cell((x[2] - ta0[2]) / tvox[2], tres[2], k)
    brick = bidx[(c0 * tres[1] + c1) * tres[2] + c2]
    if not (in0 and in1 and in2) or brick < 0:
        return -1
    k1 = k + 1
    return brick * k1 * k1 * k1 + (f0 * k1 + f1) * k1 + f2


@njit(**_inline)
def corner_weights(frac, w):
    """Trilinear weights (8,) in corner order (a, b, c) -> 4a + 2b + c."""
    for a in range(2):
        wa = frac[0] if a else 1.0 - frac[0]
        for b in range(2):
            wb = frac[1] if b else 1.0 - frac[1]
            for c in range(2):
                wc = frac[2] if c else 1.0 - frac[2]
                w[4 * a + 2 * b + c] = wa * wb * wc


@njit(**_inline)
def corner_offset(i, k1):
    """Pool offset of corner i = 4a + 2b + c of a fine voxel: (a * k1 + b) * k1 + c."""
    return ((i >> 2) * k1 + ((i >> 1) & 1)) * k1 + (i & 1)


@njit(**_inline)
def density_at(x, tr, frac, unc, w):
    """sigma at a point (0 outside the bricks), as NerfTree.density."""
    base = locate(x, tr, frac, unc)
    if base < 0:
        return 0.0
    corner_weights(frac, w)
    sigma, k1 = tr[8], tr[10] + 1
    raw = 0.0
    for i in range(8):
        raw += w[i] * sigma[base + corner_offset(i, k1)]
    return math.exp(min(raw, RAW_SIGMA_MAX))


@njit(**_inline)
def sample_at(x, basis, tr, frac, unc, w, rgb):
    """sigma and colour (3,) into `rgb` at a point, as NerfTree.query + sh_to_rgb."""
    base = locate(x, tr, frac, unc)
    if base < 0:
        return 0.0  # no density: the colour never enters the composite
    corner_weights(frac, w)
    sigma, sh, k1 = tr[8], tr[9], tr[10] + 1
    raw = 0.0
    s0 = 0.0
    s1 = 0.0
    s2 = 0.0
    for i in range(8):
        v = base + corner_offset(i, k1)
        raw += w[i] * sigma[v]
        # This corner's colour logits, then weighted: sum_c w_c (sum_k sh_ck Y_k).
        q0 = 0.0
        q1 = 0.0
        q2 = 0.0
        for b in range(9):
            q0 += sh[v, b] * basis[b]
            q1 += sh[v, 9 + b] * basis[b]
            q2 += sh[v, 18 + b] * basis[b]
        s0 += w[i] * q0
        s1 += w[i] * q1
        s2 += w[i] * q2
    rgb[0] = 1.0 / (1.0 + math.exp(-s0))
    rgb[1] = 1.0 / (1.0 + math.exp(-s1))
    rgb[2] = 1.0 / (1.0 + math.exp(-s2))
    return math.exp(min(raw, RAW_SIGMA_MAX))


# ---- sample selection (coarse + pivots) --------------------------------------------------
@njit(**_inline)
def select_samples(o, d, t_lo, t_hi, tr, sp, wbuf, keep, sel, scratch):
    """Valid (coarse) sampling and pivot selection of one ray.

    Fills keep[k] (step k occupied), sel[k] (interval k refined); returns (t_in, n, n_coarse)
    with n the number of steps looked at (n = 0: the ray misses). The coarse pass stops once
    transmittance falls below the termination threshold, but still looks `dilate` steps
    further so that a dilated pivot neighbour is refined as on the torch path.
    """
    step, near, thr, dilate, max_piv, etr = sp[0], sp[1], sp[2], int(sp[4]), int(sp[5]), sp[6]
    t_in, t_out = intersect_box(o, d, tr[11], near)
    t_in = max(t_in, t_lo)
    t_out = min(t_out, t_hi)
    if not t_out > t_in:
        return t_in, 0, 0
    n = min(max(int(math.ceil((t_out - t_in) / step)), 1), wbuf.shape[0])
    frac, unc, w, x = scratch[0], scratch[1], scratch[2], scratch[3]
    # Coarse weights stop mattering below the pivot threshold, never later than `etr`.
    stop = min(etr, thr)
    trans = 1.0
    n_coarse = 0
    last = n   # steps to look at; shrinks once the ray is opaque
    k = 0
    while k < last:
        t = t_in + (k + 0.5) * step
        for a in range(3):
            x[a] = o[a] + t * d[a]
        keep[k] = occupied(x, tr)
        wbuf[k] = 0.0
        if keep[k] and trans >= stop:
            tau = density_at(x, tr, frac, unc, w) * step
            e = math.exp(-tau)
            wbuf[k] = trans * (1.0 - e)
            trans *= e
            n_coarse += 1
            if trans < stop:
                last = min(n, k + 1 + dilate)
        k += 1
    n = last
    # Pivots: weight above the threshold, among the `max_piv` heaviest of the ray.
    kth = -np.inf
    if max_piv > 0:
        count = 0
        for k in range(n):
            if wbuf[k] > thr:
                count += 1
        if count > max_piv:
            kth = kth_largest(wbuf, n, max_piv, scratch[4])
    for k in range(n):
        sel[k] = False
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


# ---- forward ------------------------------------------------------------------------------
@njit(**_inline)
def march_ray(o, d, t_lo, t_hi, bg, tr, sp, bufs, scratch, out):
    """Render one ray: out = (r, g, b, alpha, t-weighted sum); returns (n_coarse, n_fine)."""
    wbuf, keep, sel = bufs
    t_in, n, n_coarse = select_samples(o, d, t_lo, t_hi, tr, sp, wbuf, keep, sel, scratch)
    step, per, etr = sp[0], int(sp[3]), sp[6]
    sub = step / per
    frac, unc, w, x, basis, rgb = scratch[0], scratch[1], scratch[2], scratch[3], scratch[5], scratch[6]
    sh_basis(d, basis)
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
            for a in range(3):
                x[a] = o[a] + t * d[a]
            sigma = sample_at(x, basis, tr, frac, unc, w, rgb)
            n_fine += 1
            if sigma == 0.0:
                continue
            e = math.exp(-sigma * sub)
            wt = trans * (1.0 - e)
            alpha += wt
            r += wt * rgb[0]
            g += wt * rgb[1]
            b += wt * rgb[2]
            tsum += wt * t
            trans *= e
            if trans < etr:
                break
    out[0] = r + (1.0 - alpha) * bg[0]
    out[1] = g + (1.0 - alpha) * bg[1]
    out[2] = b + (1.0 - alpha) * bg[2]
    out[3] = alpha
    out[4] = tsum
    return n_coarse, n_fine


@njit(**_inline)
def depth_of(alpha, tsum, zscale):
    """Expected depth as the torch path: tsum / alpha where alpha > 1e-4, else 0; times zscale."""
    return tsum / max(alpha, 1e-4) * zscale if alpha > 1e-4 else 0.0


@njit(**_opts)
def render_rays(o, d, zscale, t_lo, t_hi, bg, tr, sp, work, rgb, alpha, depth):
    """Rays o, d (R, 3) f64 (unit d), zscale, t_lo, t_hi (R,) -> rgb (R, 3), alpha, depth (R,)
    (float32 outputs filled in place); returns (coarse, fine) sample counts. `work` is
    march.work_arrays' (bufs, scratch, out, o, d)."""
    bufs, scratch, out = work[0], work[1], work[2]
    nc = 0
    nf = 0
    for i in range(o.shape[0]):
        c, f = march_ray(o[i], d[i], t_lo[i], t_hi[i], bg, tr, sp, bufs, scratch, out)
        nc += c
        nf += f
        rgb[i, 0], rgb[i, 1], rgb[i, 2] = out[0], out[1], out[2]
        alpha[i] = out[3]
        depth[i] = depth_of(out[3], out[4], zscale[i])
    return nc, nf


@njit(**_opts)
def render_views(c2w, intr, bg, tr, sp, work, rgb, alpha, depth):
    """Cameras c2w (N, 4, 4) f64, intr = (fx, fy, cx, cy) -> rgb (N, H, W, 3), alpha, depth
    (N, H, W) in place. Rays as drwlc.nerf.rays.camera_rays: pixel centres at i + 0.5, the
    camera looking down -z, +y up; returns (coarse, fine) sample counts."""
    bufs, scratch, out, o, d = work
    fx, fy, cx, cy = intr[0], intr[1], intr[2], intr[3]
    h, wd = rgb.shape[1], rgb.shape[2]
    nc = 0
    nf = 0
    for n in range(c2w.shape[0]):
        for a in range(3):
            o[a] = c2w[n, a, 3]
        # Tiles of TILE x TILE pixels: neighbouring rays meet the same bricks, and a tile's
        # bricks stay in cache where a whole image row's would not.
        for ty in range(0, h, TILE):
            for tx in range(0, wd, TILE):
                for j in range(ty, min(ty + TILE, h)):
                    v = -(j + 0.5 - cy) / fy
                    for i in range(tx, min(tx + TILE, wd)):
                        u = (i + 0.5 - cx) / fx
                        norm = math.sqrt(u * u + v * v + 1.0)
                        for a in range(3):
                            d[a] = (c2w[n, a, 0] * u + c2w[n, a, 1] * v - c2w[n, a, 2]) / norm
                        c, f = march_ray(o, d, -np.inf, np.inf, bg, tr, sp, bufs, scratch, out)
                        nc += c
                        nf += f
                        rgb[n, j, i, 0], rgb[n, j, i, 1], rgb[n, j, i, 2] = out[0], out[1], out[2]
                        alpha[n, j, i] = out[3]
                        depth[n, j, i] = depth_of(out[3], out[4], 1.0 / norm)
    return nc, nf


# ---- forward-mode pose Jacobian -----------------------------------------------------------
@njit(**_inline)
def sample_jac(x, dd, basis, tr, scratch, js):
    """sigma and colour at a point x (3,), with their derivatives w.r.t. the pose parameters,
    given js[0] = dx (3, P) = d x / d p and dd (3, P) = d direction / d p.

    Fills scratch[6] = colour (3,), js[2] = d colour / d p (3, P), js[3] = d sigma / d p (P,);
    returns sigma (0 outside the bricks, and then the derivatives are not filled).
    """
    frac, unc, w, rgb = scratch[0], scratch[1], scratch[2], scratch[6]
    dx, dbasis, drgb, dsig, q, _, gsc, draw, s, ds, dsd = js
    base = locate(x, tr, frac, unc)
    if base < 0:
        return 0.0
    corner_weights(frac, w)
    sigma_pool, sh, k = tr[8], tr[9], tr[10]
    k1 = k + 1
    tvox = tr[7]
    for a in range(3):
        # d frac_a / d x_a = k / voxel_a, zero where the local coordinate was clamped.
        gsc[a] = k / tvox[a] if unc[a] else 0.0
        draw[a] = 0.0  # d raw / d frac
        s[a] = 0.0     # colour logits
        for b in range(3):
            ds[a, b] = 0.0   # d logit_a / d frac_b
            dsd[a, b] = 0.0  # d logit_a / d direction_b
    for i in range(27):
        q[i] = 0.0  # interpolated SH coefficients, for the direction term
    raw = 0.0
    for i in range(8):
        a, b, c = i >> 2, (i >> 1) & 1, i & 1
        fa = frac[0] if a else 1.0 - frac[0]
        fb = frac[1] if b else 1.0 - frac[1]
        fc = frac[2] if c else 1.0 - frac[2]
        dw0 = (fb * fc) if a else -(fb * fc)
        dw1 = (fa * fc) if b else -(fa * fc)
        dw2 = (fa * fb) if c else -(fa * fb)
        v = base + corner_offset(i, k1)
        sv = sigma_pool[v]
        raw += w[i] * sv
        draw[0] += dw0 * sv
        draw[1] += dw1 * sv
        draw[2] += dw2 * sv
        for ch in range(3):
            lg = 0.0
            for bb in range(9):
                cf = sh[v, 9 * ch + bb]
                lg += cf * basis[bb]
                q[9 * ch + bb] += w[i] * cf
            s[ch] += w[i] * lg
            ds[ch, 0] += dw0 * lg
            ds[ch, 1] += dw1 * lg
            ds[ch, 2] += dw2 * lg
    sigma = math.exp(min(raw, RAW_SIGMA_MAX))
    live = raw <= RAW_SIGMA_MAX  # the clamp passes no gradient above it
    for ch in range(3):
        rgb[ch] = 1.0 / (1.0 + math.exp(-s[ch]))
        for bb in range(9):
            cf = q[9 * ch + bb]
            for a in range(3):
                dsd[ch, a] += cf * dbasis[bb, a]
    for p in range(dx.shape[1]):
        df0 = gsc[0] * dx[0, p]
        df1 = gsc[1] * dx[1, p]
        df2 = gsc[2] * dx[2, p]
        dsig[p] = sigma * (draw[0] * df0 + draw[1] * df1 + draw[2] * df2) if live else 0.0
        for ch in range(3):
            dl = (ds[ch, 0] * df0 + ds[ch, 1] * df1 + ds[ch, 2] * df2
                  + dsd[ch, 0] * dd[0, p] + dsd[ch, 1] * dd[1, p] + dsd[ch, 2] * dd[2, p])
            drgb[ch, p] = rgb[ch] * (1.0 - rgb[ch]) * dl
    return sigma


@njit(**_inline)
def jacobian_ray(o, d, do, dd, bg, tr, sp, bufs, scratch, js, out, j_rgb, j_alpha):
    """One ray's rgb and alpha into out[:4], J_rgb (3, P) and J_alpha (P,) in place.

    The samples (coarse, pivots, fine t's) are those of the forward pass and held fixed; the
    derivative flows through x_i = o + t_i d (trilinear interpolation, density activation,
    SH basis of d) and the compositing, as torch autograd does on the torch path.
    """
    wbuf, keep, sel = bufs
    t_in, n, _ = select_samples(o, d, -np.inf, np.inf, tr, sp, wbuf, keep, sel, scratch)
    step, per, etr = sp[0], int(sp[3]), sp[6]
    sub = step / per
    x, basis, rgb = scratch[3], scratch[5], scratch[6]
    dx, dbasis, drgb, dsig, dcum = js[0], js[1], js[2], js[3], js[5]
    P = do.shape[1]
    sh_basis(d, basis)
    sh_basis_grad(d, dbasis)
    trans = 1.0
    alpha = 0.0
    r = 0.0
    g = 0.0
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
            for a in range(3):
                x[a] = o[a] + t * d[a]
                for p in range(P):
                    dx[a, p] = do[a, p] + t * dd[a, p]
            sigma = sample_jac(x, dd, basis, tr, scratch, js)
            if sigma == 0.0:
                continue
            e = math.exp(-sigma * sub)
            a_i = 1.0 - e
            wt = trans * a_i
            alpha += wt
            r += wt * rgb[0]
            g += wt * rgb[1]
            b += wt * rgb[2]
            for p in range(P):
                dtau = dsig[p] * sub
                # w = T a with T = exp(-sum_{j<i} tau_j), a = 1 - exp(-tau_i).
                dw = trans * (e * dtau - dcum[p] * a_i)
                j_alpha[p] += dw
                for ch in range(3):
                    j_rgb[ch, p] += dw * rgb[ch] + wt * drgb[ch, p]
                dcum[p] += dtau
            trans *= e
            if trans < etr:
                break
    out[0] = r + (1.0 - alpha) * bg[0]
    out[1] = g + (1.0 - alpha) * bg[1]
    out[2] = b + (1.0 - alpha) * bg[2]
    out[3] = alpha
    for ch in range(3):
        for p in range(P):
            j_rgb[ch, p] -= j_alpha[p] * bg[ch]  # the background term (1 - alpha) bg


@njit(**_opts)
def render_jacobian(o, d, do, dd, bg, tr, sp, work, js, rgb, alpha, j_rgb, j_alpha):
    """Rays o, d (R, 3) and their derivatives dO, dD (R, 3, P) -> rgb (R, 3), alpha (R,),
    J_rgb (R, 3, P), J_alpha (R, P), all filled in place (`js`: march.jacobian_work_arrays)."""
    bufs, scratch, out = work[0], work[1], work[2]
    for i in range(o.shape[0]):
        jacobian_ray(o[i], d[i], do[i], dd[i], bg, tr, sp, bufs, scratch, js, out, j_rgb[i], j_alpha[i])
        rgb[i, 0], rgb[i, 1], rgb[i, 2] = out[0], out[1], out[2]
        alpha[i] = out[3]
