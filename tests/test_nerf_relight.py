"""Normals and relighting of a NerfTree: a sphere's normals point outward, a render relit under
the rig's own light is the baked render, under another light it moves toward the truth."""

from __future__ import annotations

import json
import math
from dataclasses import asdict

import numpy as np
import pytest
import torch
from nerf_toys import RADIUS, ToySphere, full_occupancy, toy_renderer

from drwlc.core.errors import InputError
from drwlc.geometry.viewpoint import viewpoint_to_c2w
from drwlc.nerf.field import density_normals
from drwlc.nerf.rays import Intrinsics, camera_rays
from drwlc.nerf.relight import RIG_DEFAULT, UNIFORM, Light, relight, relight_with, rig_light, shading
from drwlc.nerf.render import Renderer
from drwlc.nerf.tree import NerfTree

VIEWS = np.array([[30.0, 20.0, 1.3], [200.0, 55.0, 1.3]])
SIZE, FOV = 32, 40.0


def angle_deg(a: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
    a = a / a.norm(dim=-1, keepdim=True)
    b = b / b.norm(dim=-1, keepdim=True)
    return torch.rad2deg(torch.acos((a * b).sum(-1).clamp(-1.0, 1.0)))


def surface_normals(out, viewpoints, size=SIZE, fov=FOV):
    """The outward normal (N * H * W, 3) of a sphere about the origin where each pixel's ray ends
    in the render `out` (its expected depth): what its normal map should show there."""
    c2w = torch.as_tensor(viewpoint_to_c2w(viewpoints[:, 0], viewpoints[:, 1], viewpoints[:, 2]), dtype=torch.float32)
    o, d, zs = camera_rays(c2w, Intrinsics.from_fov(size, fov))
    t = out.depth.reshape(-1) / zs.reshape(1, -1).expand(len(viewpoints), -1).reshape(-1)
    p = o.reshape(-1, 3) + t[:, None] * d.reshape(-1, 3)
    return torch.nn.functional.normalize(p, dim=-1)


def normal_errors(renderer, viewpoints=VIEWS, size=SIZE, min_length=0.9):
    """Angles (degrees) between the normal map and the sphere's normal on the solid pixels."""
    out = renderer.render_viewpoints(viewpoints, size, FOV, normals=True)
    assert out.normals.shape == (len(viewpoints), size, size, 3) and not out.normals.requires_grad
    solid = out.alpha.reshape(-1) > 0.99
    assert int(solid.sum()) > 100
    n = out.normals.reshape(-1, 3)
    # Composited unit normals: about unit length on the surface, nothing on the background.
    assert float(n[solid].norm(dim=-1).mean()) > min_length
    empty = out.alpha.reshape(-1) < 1e-3
    assert empty.any() and float(n[empty].norm(dim=-1).max()) < 1e-2
    return angle_deg(n[solid], surface_normals(out, viewpoints, size)[solid])


@pytest.fixture(scope="module")
def sphere_tree():
    return NerfTree.bake(ToySphere(), full_occupancy(16), subdiv=3)


class LitSphere(ToySphere):
    """The toy sphere with its colour shaded by `light` at the sphere's true normal, as the rig's
    renderer bakes its light into what a capture sees."""

    def __init__(self, light: Light):
        super().__init__()
        self.light = light

    def query(self, x):
        from drwlc.nerf.sh import rgb_to_sh_dc, sh_basis, sh_to_rgb

        sigma, sh = super().query(x)
        albedo = sh_to_rgb(sh, sh_basis(torch.nn.functional.normalize(x, dim=-1)))
        return sigma, rgb_to_sh_dc(albedo * shading(x, self.light))


@pytest.mark.parametrize("kind", ["field exact", "tree"])
def test_density_normals_on_a_sphere_point_outward(sphere_tree, kind):
    g = torch.Generator().manual_seed(0)
    u = torch.nn.functional.normalize(torch.randn(400, 3, generator=g), dim=-1)
    if kind == "tree":
        # The renderer's default step (one coarse voxel): the exact gradient of the trilinear
        # tree is piecewise constant per fine voxel, up to ~18 degrees off on this sharp sphere.
        n = density_normals(sphere_tree, u * RADIUS, float(sphere_tree.occupancy.voxel.min()))
    else:
        n = density_normals(ToySphere(), u * RADIUS)
    assert float(angle_deg(n, u).max()) < (5.0 if kind == "tree" else 0.1), kind


@pytest.mark.parametrize("kind", ["field exact", "tree exact", "tree"])
def test_normal_map_of_a_sphere_points_outward(sphere_tree, kind):
    field = ToySphere() if kind == "field exact" else sphere_tree
    step = 0.0 if "exact" in kind else None  # None: the renderer's default, one coarse voxel
    err = normal_errors(Renderer(field, full_occupancy(16), toy_renderer().sampling, (1, 1, 1), step))
    # Measured: field exact 0.1 mean / 0.2 at the 95th percentile, tree exact 1.4 / 3.5, tree 2.4 / 3.9.
    bound = {"field exact": (0.5, 1.0), "tree exact": (2.5, 5.0), "tree": (3.5, 5.0)}[kind]
    assert float(err.mean()) < bound[0] and float(err.quantile(0.95)) < bound[1], (kind, err.mean(), err.quantile(0.95))


def test_normals_leave_the_render_unchanged():
    r = toy_renderer()  # an analytic field: the torch path either way, as normal maps take
    plain = r.render_viewpoints(VIEWS, SIZE, FOV)
    with_normals = r.render_viewpoints(VIEWS, SIZE, FOV, normals=True)
    assert plain.normals is None and plain.keys() == ("rgb", "alpha", "depth")
    assert with_normals.keys() == ("rgb", "alpha", "depth", "normals")
    assert torch.equal(plain.rgb, with_normals.rgb) and torch.equal(plain.alpha, with_normals.alpha)


def _psnr(a, b) -> float:
    return -10.0 * math.log10(max(float(((a - b) ** 2).mean()), 1e-12))


NEW = Light(direction=(-0.7, -0.6, 0.35), ambient=0.35, diffuse=0.75, colour=(1.0, 0.8, 0.6))


def test_relit_under_the_rig_light_is_the_baked_render_and_other_lights_approach_the_truth():
    lit = NerfTree.bake(LitSphere(RIG_DEFAULT), full_occupancy(16), subdiv=3)
    sampling = toy_renderer().sampling
    out = Renderer(lit, lit.occupancy, sampling, background=(1, 1, 1)).render_viewpoints(VIEWS, SIZE, FOV, normals=True)
    baked = out.rgb.clamp(0, 1)
    same = relight(baked, out.alpha, out.normals, RIG_DEFAULT.direction, RIG_DEFAULT.ambient, RIG_DEFAULT.diffuse,
                   rig=RIG_DEFAULT)
    assert _psnr(same, baked) > 35.0
    truth = toy_renderer(LitSphere(NEW)).render_viewpoints(VIEWS, SIZE, FOV).rgb.clamp(0, 1)
    relit = relight_with(baked, out.alpha, out.normals, NEW, RIG_DEFAULT)
    assert _psnr(relit, truth) > 30.0 and _psnr(relit, truth) > _psnr(baked, truth) + 5.0


def test_uniform_rig_light_takes_the_colour_as_albedo():
    rgb = torch.tensor([[0.2, 0.5, 0.9]])
    n = torch.tensor([[0.0, 0.0, 1.0]])
    same = relight_with(rgb, torch.ones(1), n, UNIFORM, UNIFORM)
    assert torch.allclose(same, rgb, atol=1e-6)
    top = relight(rgb, torch.ones(1), n, (0, 0, 1), 0.5, 0.5, rig=UNIFORM)  # ambient + full diffuse = 1
    assert torch.allclose(top, rgb, atol=1e-6)


@pytest.mark.parametrize("kwargs, where", [
    ({"light_dir": (0.0, 0.0, 0.0)}, "direction"),
    ({"light_dir": (0.0, float("nan"), 1.0)}, "direction"),
    ({"light_dir": (0.0, 1.0)}, "direction"),
    ({"light_dir": (0.0, 0.0, 1.0), "ambient": -0.1}, "ambient"),
    ({"light_dir": (0.0, 0.0, 1.0), "colour": (1.0, 2.0)}, "colour"),
])
def test_bad_light_is_one_line_naming_the_parameter(kwargs, where):
    one = torch.ones(1, 3)
    with pytest.raises(InputError, match=where) as e:
        relight(one, torch.ones(1), one, **kwargs, rig=RIG_DEFAULT)
    assert "\n" not in str(e.value)


def test_rig_light_reads_the_capture_record(tmp_path):
    from drwlc.capture.config import CaptureConfig

    doc = {"camera_angle_x": 0.7, "frames": []}
    (tmp_path / "transforms.json").write_text(json.dumps(doc))
    assert rig_light(tmp_path) == UNIFORM  # a real capture: the documented assumption
    doc["lighting"] = asdict(CaptureConfig(light_direction=[0.0, 3.0, 4.0]).lighting())  # what simulate_capture writes
    (tmp_path / "transforms.json").write_text(json.dumps(doc))
    light = rig_light(tmp_path)
    assert light.direction == pytest.approx((0.0, 0.6, 0.8)) and (light.ambient, light.diffuse) == (0.6, 0.35)
    doc["lighting"]["direction"] = [0, 0, 0]
    (tmp_path / "transforms.json").write_text(json.dumps(doc))
    with pytest.raises(InputError, match="transforms.json: lighting.direction"):
        rig_light(tmp_path)
