"""The compiled NerfTree marcher against the torch path: rays, views, the pose Jacobian, the
fallback, and the compact tree file."""

from __future__ import annotations

import warnings

import numpy as np
import pytest
import torch
from nerf_toys import BOX, ToySphere, full_occupancy, toy_renderer

from drwlc.geometry.viewpoint import viewpoint_to_c2w
from drwlc.nerf import march
from drwlc.nerf.rays import Intrinsics, camera_rays
from drwlc.nerf.render import Renderer
from drwlc.nerf.tree import FORMAT, NerfTree

pytestmark = pytest.mark.skipif(not march.available(), reason="compiled marcher unavailable (see its warning)")


@pytest.fixture(scope="module")
def sparse_tree() -> NerfTree:
    """The toy sphere baked only where it is (a sparse occupancy, so skipping matters)."""
    occ = full_occupancy(16)
    occ.density = ToySphere().density(occ.centres()).reshape(occ.res)
    occ.set_threshold(0.01, float(occ.voxel.min()))
    occ.dilate(1)
    return NerfTree.bake(ToySphere(), occ, subdiv=3)


@pytest.fixture()
def torch_path(monkeypatch):
    """Force the torch path (what DRWLC_NO_COMPILE does, without the warning)."""
    def use_torch():
        monkeypatch.setattr(march, "available", lambda: False)
    return use_torch


def random_rays(n: int, seed: int = 0):
    """Unit rays (n, 3) x 2 of every kind: through the sphere, missing the box, grazing its
    faces and edges, starting inside it, and along the axes."""
    g = torch.Generator().manual_seed(seed)
    lo, hi = torch.tensor(BOX[0]), torch.tensor(BOX[1])
    m = n // 5
    o1 = (torch.rand(m, 3, generator=g) - 0.5) * 3.0           # toward the sphere
    d1 = (torch.rand(m, 3, generator=g) - 0.5) * 0.6 - o1
    o2 = (torch.rand(m, 3, generator=g) - 0.5) * 3.0           # away from the box: misses
    d2 = o2 + (torch.rand(m, 3, generator=g) - 0.5) * 0.1
    o3 = lo + torch.rand(m, 3, generator=g) * (hi - lo)        # starting inside the box
    d3 = torch.randn(m, 3, generator=g)
    # Grazing: through points on the box's faces and edges, nearly within the face.
    p = lo + torch.rand(m, 3, generator=g) * (hi - lo)
    axis = torch.randint(0, 3, (m,), generator=g)
    p[torch.arange(m), axis] = torch.where(torch.rand(m, generator=g) < 0.5, lo[axis], hi[axis])
    p[: m // 2, (axis[: m // 2] + 1) % 3] = hi[(axis[: m // 2] + 1) % 3]  # on an edge
    t = torch.randn(m, 3, generator=g)
    t[torch.arange(m), axis] = 1e-4 * torch.randn(m, generator=g)
    o4, d4 = p - 2.0 * t / t.norm(dim=1, keepdim=True), t
    k = n - 4 * m                                               # along the axes, some inside
    o5 = (torch.rand(k, 3, generator=g) - 0.5) * 1.2
    d5 = torch.zeros(k, 3)
    d5[torch.arange(k), torch.randint(0, 3, (k,), generator=g)] = torch.where(
        torch.rand(k, generator=g) < 0.5, -1.0, 1.0)
    o = torch.cat([o1, o2, o3, o4, o5])
    d = torch.cat([d1, d2, d3, d4, d5])
    return o, d / d.norm(dim=1, keepdim=True)


def _render(r, o, d, **kw):
    with torch.no_grad():
        return r.render_rays(o, d, **kw)


def test_compiled_rays_match_torch(sparse_tree, torch_path):
    r = toy_renderer(sparse_tree)
    r.occupancy = sparse_tree.occupancy
    o, d = random_rays(3000)
    zs = 0.5 + torch.rand(o.shape[0])
    bg = torch.tensor([0.2, 0.5, 0.9])
    a = _render(r, o, d, zscale=zs, background=bg)
    torch_path()
    b = _render(r, o, d, zscale=zs, background=bg)
    assert float(b["alpha"].max()) > 0.99 and float(b["alpha"].min()) == 0.0  # hits and misses
    # Early termination drops at most 1e-4 of a ray's light.
    assert float((a["rgb"] - b["rgb"]).abs().max()) < 2e-4
    assert float((a["alpha"] - b["alpha"]).abs().max()) < 2e-4
    solid = b["alpha"] > 0.5
    assert torch.allclose(a["depth"][solid], b["depth"][solid], rtol=1e-3, atol=1e-4)


def test_compiled_rays_exact_without_early_termination(sparse_tree, torch_path, monkeypatch):
    """With termination off the samples are the torch path's, one for one."""
    monkeypatch.setattr(march, "TERMINATE_TRANSMITTANCE", 0.0)
    r = toy_renderer(sparse_tree)
    r.occupancy = sparse_tree.occupancy
    o, d = random_rays(2000, seed=1)
    lo = torch.rand(o.shape[0]) * 0.5                  # explicit bounds are honoured too
    hi = lo + 0.4 + torch.rand(o.shape[0])
    a = _render(r, o, d, t_lo=lo, t_hi=hi)
    torch_path()
    b = _render(r, o, d, t_lo=lo, t_hi=hi)
    assert (a["n_coarse"], a["n_fine"]) == (b["n_coarse"], b["n_fine"])
    for key in ("rgb", "alpha", "depth"):
        assert float((a[key] - b[key]).abs().max()) < 2e-5, key


def test_compiled_views_follow_the_camera_convention(sparse_tree, torch_path):
    """Whole views (non-square, off-centre intrinsics, many cameras in one call) equal the
    same rays rendered one by one, and agree with the torch path's views (ray bounds)."""
    r = Renderer(sparse_tree, sparse_tree.occupancy, toy_renderer().sampling, background=(1.0, 1.0, 1.0))
    intr = Intrinsics(40, 30, 45.0, 41.0, 18.5, 16.0)
    c2w = torch.as_tensor(np.stack([viewpoint_to_c2w(t, p, 1.3) for t, p in ((10, 30), (200, 70), (95, 5))]),
                          dtype=torch.float32)
    views = r.render_c2w(c2w, None, intrinsics=intr)
    assert views.rgb.shape == (3, 30, 40, 3) and views.depth.shape == (3, 30, 40)
    o, d, zs = camera_rays(c2w, intr)
    rays = _render(r, o.reshape(-1, 3), d.reshape(-1, 3), zscale=zs.reshape(1, -1).expand(3, -1).reshape(-1))
    assert float((views.rgb.reshape(-1, 3) - rays["rgb"]).abs().max()) < 1e-5
    assert float((views.depth.reshape(-1) - rays["depth"]).abs().max()) < 1e-4
    torch_path()
    ref = r.render_c2w(c2w, None, intrinsics=intr)
    mse = float(((views.rgb - ref.rgb) ** 2).mean())
    assert -10 * np.log10(max(mse, 1e-12)) > 40.0
    assert float(((views.alpha > 0.5) ^ (ref.alpha > 0.5)).float().mean()) < 0.01


def _jacobian_case(seed=0, n=400, p=6):
    g = torch.Generator().manual_seed(seed)
    o = (torch.rand(n, 3, generator=g) - 0.5) * 3.0
    d = (torch.rand(n, 3, generator=g) - 0.5) * 0.7 - o   # most hit the sphere, some miss
    d = d / d.norm(dim=1, keepdim=True)
    dO = torch.randn(n, 3, p, generator=g)
    dD = 0.1 * torch.randn(n, 3, p, generator=g)
    dD = dD - d[:, :, None] * (d[:, :, None] * dD).sum(1, keepdim=True)  # keeps d unit to first order
    return o, d, dO, dD


@pytest.mark.parametrize("background", [(1.0, 1.0, 1.0), (0.2, 0.5, 0.9)])
def test_pose_jacobian_matches_autograd(sparse_tree, torch_path, background):
    r = Renderer(sparse_tree, sparse_tree.occupancy, toy_renderer().sampling, background=background)
    o, d, dO, dD = _jacobian_case()
    rgb, alpha, j_rgb, j_alpha = r.render_jacobian(o, d, dO, dD)
    assert j_rgb.shape == (400, 3, 6) and j_alpha.shape == (400, 6)
    fwd = _render(r, o, d)
    assert float((rgb - fwd["rgb"]).abs().max()) < 2e-4 and float((alpha - fwd["alpha"]).abs().max()) < 2e-4
    torch_path()  # torch autograd on render_rays, one backward pass an output channel
    rgb_t, alpha_t, j_rgb_t, j_alpha_t = r.render_jacobian(o, d, dO, dD)
    assert float(j_alpha_t.abs().max()) > 10.0  # the rays cross the sphere's edge: real gradients
    scale = float(j_rgb_t.abs().max())
    assert float((j_rgb - j_rgb_t).abs().max()) < 1e-3 * scale
    assert float((j_alpha - j_alpha_t).abs().max()) < 1e-3 * float(j_alpha_t.abs().max())
    assert float((j_rgb - j_rgb_t).norm() / j_rgb_t.norm()) < 1e-4


def test_fallback_when_compilation_is_disabled(sparse_tree, monkeypatch):
    r = toy_renderer(sparse_tree)
    vp = np.array([[30.0, 20.0, 1.3]])
    fast = r.render_viewpoints(vp, 24, 40.0)
    monkeypatch.setenv("DRWLC_NO_COMPILE", "1")
    monkeypatch.setattr(march, "_warned", False)
    monkeypatch.setattr(march, "render_views", None)  # must not be reached
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        slow = r.render_viewpoints(vp, 24, 40.0)
        again = r.render_viewpoints(vp, 24, 40.0)
    lines = [str(w.message) for w in caught if issubclass(w.category, RuntimeWarning)]
    assert len(lines) == 1 and "DRWLC_NO_COMPILE" in lines[0] and "\n" not in lines[0]
    assert torch.equal(slow.rgb, again.rgb)
    assert float((slow.rgb - fast.rgb).abs().max()) < 0.05


def test_fallback_when_compilation_fails(sparse_tree, monkeypatch):
    def broken():
        raise RuntimeError("no compiler here")
    monkeypatch.setattr(march, "_kernels", None)
    monkeypatch.setattr(march, "_failure", None)
    monkeypatch.setattr(march, "_warned", False)
    monkeypatch.setattr(march, "_load_kernels", broken)
    with pytest.warns(RuntimeWarning, match="compilation failed.*no compiler here"):
        assert not march.available()
    out = toy_renderer(sparse_tree).render_viewpoints(np.array([[0.0, 10.0, 1.3]]), 16, 40.0)
    assert out.rgb.shape == (1, 16, 16, 3)


def test_network_and_gradients_stay_on_torch(sparse_tree):
    """No compiled path for the network field or when a pose gradient is asked for."""
    assert not toy_renderer().compiled()            # the analytic field, like the network
    r = toy_renderer(sparse_tree)
    assert r.compiled()
    c2w = torch.as_tensor(viewpoint_to_c2w(30.0, 20.0, 1.3), dtype=torch.float32)[None].requires_grad_(True)
    out = r.render_c2w(c2w, 16, 40.0)
    assert out.rgb.requires_grad
    out.rgb.sum().backward()
    assert torch.isfinite(c2w.grad).all()


def test_compact_file_round_trip_and_old_format(sparse_tree, tmp_path):
    sparse_tree.save(tmp_path / "tree.pt")
    back, _ = NerfTree.load(tmp_path / "tree.pt")
    assert torch.equal(back.sigma_pool, sparse_tree.sigma_pool)
    assert torch.equal(back.sh_codes, sparse_tree.sh_codes)
    assert torch.equal(back.brick_index, sparse_tree.brick_index)
    # A version-1 file: per-brick pools with float16 SH.
    old = {"format": FORMAT, "version": 1, "occupancy": sparse_tree.occupancy.state_dict(),
           "subdiv": sparse_tree.subdiv, "brick_index": sparse_tree.brick_index.int(),
           "sigma_pool": sparse_tree.sigma_pool, "sh_pool": sparse_tree.sh_pool.to(torch.float16), "extra": {"a": 1}}
    torch.save(old, tmp_path / "old.pt")
    legacy, extra = NerfTree.load(tmp_path / "old.pt")
    assert extra == {"a": 1}
    vp = np.array([[10.0, 30.0, 1.3], [250.0, 5.0, 1.2]])
    a = toy_renderer(back).render_viewpoints(vp, 32, 40.0)
    b = toy_renderer(legacy).render_viewpoints(vp, 32, 40.0)
    c = toy_renderer(sparse_tree).render_viewpoints(vp, 32, 40.0)
    assert torch.equal(a.rgb, c.rgb)
    assert -10 * np.log10(max(float(((a.rgb - b.rgb) ** 2).mean()), 1e-12)) > 45.0
    # Shared faces are stored once.
    assert (tmp_path / "tree.pt").stat().st_size < (tmp_path / "old.pt").stat().st_size / 2


def test_numba_cache_stays_out_of_the_source_tree():
    """DVC hashes drwlc/ as a stage dependency: no cache file may be written inside it."""
    from pathlib import Path

    from drwlc.nerf import march_kernels

    package = Path(march_kernels.__file__).resolve().parents[1]  # drwlc/
    for kernel in (march_kernels.render_rays, march_kernels.render_views, march_kernels.render_jacobian):
        assert package not in Path(kernel._cache._cache_path).resolve().parents
    assert not list(package.rglob("*.nbi")) and not list(package.rglob("*.nbc"))
