"""Valid (coarse) sampling skips empty space; pivotal (fine) sampling concentrates at surfaces."""

from __future__ import annotations

import torch
from nerf_toys import RADIUS, ToySphere, full_occupancy

from drwlc.geometry.viewpoint import viewpoint_to_c2w
from drwlc.nerf.occupancy import OccupancyGrid
from drwlc.nerf.rays import Intrinsics
from drwlc.nerf.sampling import packed_weights, pivotal_samples, ray_bounds, valid_samples


def block_grid():
    """An 8^3 grid over [-1, 1]^3 whose only occupied voxels are the central 2 x 2 x 2 block."""
    occ = OccupancyGrid(torch.tensor([[-1.0, -1.0, -1.0], [1.0, 1.0, 1.0]]), 8)
    occ.mask[:] = False
    occ.mask[3:5, 3:5, 3:5] = True
    return occ


def test_valid_sampling_skips_empty_space():
    occ = block_grid()
    # Rays along +x at heights y: through the block (|y| < 0.25) or past it.
    ys = torch.tensor([0.0, 0.2, -0.2, 0.7, -0.9, 0.3])
    o = torch.stack([torch.full_like(ys, -3.0), ys, torch.full_like(ys, 0.1)], -1)
    d = torch.tensor([[1.0, 0.0, 0.0]]).expand(6, 3)
    cs = valid_samples(occ, o, d, step=0.05)
    counts = torch.bincount(cs.ray, minlength=6)
    assert (counts[:3] > 0).all()
    assert (counts[3:] == 0).all(), "rays missing every occupied voxel must cost nothing"
    # Every sample lies in an occupied voxel, and they cover the block's 0.5-long chord.
    pos = o[cs.ray] + cs.t[:, None] * d[cs.ray]
    assert occ.lookup(pos).all()
    assert counts[0] == 10
    # A grid that is empty everywhere yields no samples at all.
    occ.mask[:] = False
    assert valid_samples(occ, o, d, step=0.05).count == 0


def test_ray_bounds_cover_the_occupied_block_and_skip_empty_pixels():
    occ = block_grid()
    intr = Intrinsics.from_fov(32, 40.0)
    c2w = torch.as_tensor(viewpoint_to_c2w(30.0, 20.0, 3.0), dtype=torch.float32)[None]
    seen = {}
    for pool in (1, 2):
        lo, hi = ray_bounds(occ, c2w, intr, pool=pool)
        empty = ~torch.isfinite(lo[0])
        assert empty.float().mean() > 0.3           # much of the view sees nothing
        assert (lo[0][~empty] < 3.0).all() and (hi[0][~empty] > 3.0 - 0.9).all()
        seen[pool] = ~empty
    # Single voxels splat tighter; pooled blocks are looser but still conservative.
    assert seen[1].sum() > 0 and not (seen[1] & ~seen[2]).any()
    # Every ray that meets the block is inside its pixel's bounds.
    from drwlc.nerf.rays import camera_rays
    o, d, _ = camera_rays(c2w, intr)
    cs = valid_samples(occ, o.reshape(-1, 3), d.reshape(-1, 3), 0.02)
    hit = torch.zeros(32 * 32, dtype=torch.bool)
    hit[cs.ray] = True
    assert hit.any() and not (hit & ~seen[1].reshape(-1)).any()


def test_pivotal_sampling_concentrates_near_the_surface():
    field = ToySphere()
    occ = full_occupancy(16)
    step = float(occ.voxel.min())
    # Rays from x = -2 toward the sphere at several heights below its radius.
    ys = torch.linspace(-0.2, 0.2, 9)
    o = torch.stack([torch.full_like(ys, -2.0), ys, torch.zeros_like(ys)], -1)
    d = torch.tensor([[1.0, 0.0, 0.0]]).expand_as(o).contiguous()
    cs = valid_samples(occ, o, d, step)
    w = packed_weights(field.density(o[cs.ray] + cs.t[:, None] * d[cs.ray]), step, cs.ray, o.shape[0])
    fine = pivotal_samples(cs, w, threshold=1e-3, per_pivot=4, dilate=1, max_pivots=3)
    surface = 2.0 - torch.sqrt(RADIUS ** 2 - ys ** 2)  # where each ray enters the sphere
    gap = (fine.t - surface[fine.ray]).abs()
    assert fine.count > 0
    assert (gap < 3.5 * step).all(), "fine samples must sit around the surface"
    assert float(gap.mean()) < 1.5 * step
    coarse_gap = (cs.t - surface[cs.ray]).abs()
    assert float(coarse_gap.max()) > 5 * step  # while the coarse ones span the whole box
    # At most max_pivots pivots a ray, each refined with its neighbours.
    assert torch.bincount(fine.ray).max() <= 3 * 3 * 4
    assert torch.bincount(fine.ray, minlength=9).min() > 0
    # With no weight anywhere there is no pivot, hence no fine sample.
    none = pivotal_samples(cs, torch.zeros_like(w), threshold=1e-3, per_pivot=4)
    assert none.count == 0
