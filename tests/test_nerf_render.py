"""The renderer API: shapes, white background, pose gradients, the tree against its source field."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from nerf_toys import ToySphere, full_occupancy, toy_renderer

from drwlc.core.errors import InputError
from drwlc.geometry.viewpoint import viewpoint_to_c2w
from drwlc.nerf import load_renderer
from drwlc.nerf.render import Renderer
from drwlc.nerf.tree import NerfTree


def test_render_viewpoints_shapes_and_background():
    r = toy_renderer()
    out = r.render_viewpoints(np.array([[0.0, 10.0, 1.3], [90.0, 45.0, 1.3], [200.0, 80.0, 1.6]]), 24, 40.0,
                              batch_size=2)
    assert out.rgb.shape == (3, 24, 24, 3) and out.alpha.shape == (3, 24, 24) and out.depth.shape == (3, 24, 24)
    assert 0.0 <= float(out.rgb.min()) and float(out.rgb.max()) <= 1.0 + 1e-6
    corner = out.rgb[:, 0, 0]
    assert torch.allclose(corner, torch.ones_like(corner), atol=1e-4)  # white backdrop
    assert float(out.alpha[:, 12, 12].min()) > 0.99                    # the sphere at the centre
    # z-depth at the centre pixel: the sphere's near surface, gamma - radius.
    assert abs(float(out.depth[0, 12, 12]) - 1.0) < 0.03
    assert not torch.is_grad_enabled() or not out.rgb.requires_grad


def _pose_grad(renderer, shift):
    """Gradient of the image loss with respect to the camera translation, at truth + shift."""
    true_c2w = torch.as_tensor(viewpoint_to_c2w(30.0, 20.0, 1.3), dtype=torch.float32)
    target = renderer.render_c2w(true_c2w[None], 24, 40.0).rgb
    t = (true_c2w[:3, 3] + shift).clone().requires_grad_(True)
    c2w = torch.cat([torch.cat([true_c2w[:3, :3], t[:, None]], 1), true_c2w[3:]], 0)
    out = renderer.render_c2w(c2w[None], 24, 40.0)
    loss = ((out.rgb - target) ** 2).mean()
    loss.backward()
    return t.grad


@pytest.mark.parametrize("kind", ["field", "tree"])
def test_pose_gradient_is_finite_and_points_back_to_the_truth(kind):
    field = ToySphere()
    if kind == "tree":
        occ = full_occupancy(16)
        field = NerfTree.bake(field, occ, subdiv=2)
    r = toy_renderer(field)
    true_c2w = torch.as_tensor(viewpoint_to_c2w(30.0, 20.0, 1.3), dtype=torch.float32)
    right, up = true_c2w[:3, 0], true_c2w[:3, 1]
    for shift in (0.04 * right, -0.04 * up, 0.03 * (right + up)):
        g = _pose_grad(r, shift)
        assert torch.isfinite(g).all()
        # A gradient step moves the camera back toward the true pose.
        assert float((-g) @ (-shift)) > 0, (kind, shift, g)


def test_render_viewpoints_gradient_through_theta():
    r = toy_renderer()
    target = r.render_viewpoints(np.array([[30.0, 20.0, 1.3]]), 24, 40.0).rgb
    vp = torch.tensor([[33.0, 20.0, 1.3]], dtype=torch.float64, requires_grad=True)
    out = r.render_viewpoints(vp, 24, 40.0)
    ((out.rgb - target) ** 2).mean().backward()
    assert torch.isfinite(vp.grad).all() and float(vp.grad[0, 0]) > 0  # theta too large: gradient says decrease


def test_tree_reproduces_its_source_field():
    field = ToySphere()
    occ = full_occupancy(16)
    tree = NerfTree.bake(field, occ, subdiv=3)
    a, b = toy_renderer(field), Renderer(tree, tree.occupancy, toy_renderer().sampling, background=(1, 1, 1))
    vp = np.array([[10.0, 30.0, 1.3], [250.0, 5.0, 1.2]])
    ra, rb = a.render_viewpoints(vp, 32, 40.0), b.render_viewpoints(vp, 32, 40.0)
    mse = float(((ra.rgb - rb.rgb) ** 2).mean())
    assert -10 * np.log10(mse) > 30.0
    assert float(((ra.alpha > 0.5) ^ (rb.alpha > 0.5)).float().mean()) < 0.01


def test_tree_file_round_trip_and_bad_files(tmp_path):
    tree = NerfTree.bake(ToySphere(), full_occupancy(8), subdiv=2)
    tree.save(tmp_path / "t.pt")
    back, _ = NerfTree.load(tmp_path / "t.pt")
    x = torch.rand(500, 3) * 0.8 - 0.4
    assert torch.allclose(back.density(x), tree.density(x), rtol=1e-5)
    (tmp_path / "bad.pt").write_bytes(b"not a tree")
    with pytest.raises(InputError, match="bad.pt"):
        NerfTree.load(tmp_path / "bad.pt")


def test_load_renderer_errors(tmp_path):
    with pytest.raises(InputError, match="not found"):
        load_renderer(tmp_path / "missing")
    (tmp_path / "nerf").mkdir()
    (tmp_path / "nerf" / "meta.json").write_text("{broken")
    with pytest.raises(InputError, match="meta.json"):
        load_renderer(tmp_path / "nerf")
