"""Refinement's robust parts on test_refine's toy block: the region term's Jacobian against
finite differences, the occlusion mask, the M-estimators, the robust score and the keep /
unrefined rule under it, and a third of the object covered by an occluder on a textured floor."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from test_refine import INTR, TRUTH, ToyBlock, config, detection, errors, picture, renderer, room_photo, truth_pose  # noqa: F401

from drwlc.nerf.occupancy import OccupancyGrid
from drwlc.nerf.render import Renderer, SamplingConfig
from drwlc.nerf.tree import NerfTree
from drwlc.refine import Refiner
from drwlc.refine.crop import Crop, crop_bounds, crop_level, object_rays, step
from drwlc.refine.loss import fit_colour_model, fit_gain_field, region_residuals
from drwlc.refine.refiner import render_pose
from drwlc.refine.robust import m_cost, m_weights, occlusion_mask, robust_score

ROBUST = dict(score="robust", m_estimator="cauchy", robust_scale=3.0, occlusion=3.0)


@pytest.fixture(scope="module")
def smooth_renderer():
    """The toy block with every voxel marked occupied: its alpha is smooth in the pose (with
    test_refine's tight occupancy, rays entering and leaving occupied voxels make alpha jump,
    and finite differences see the jumps, not the derivative)."""
    occ = OccupancyGrid(ToyBlock.aabb, 20)
    occ.mask = torch.ones(occ.res, dtype=torch.bool)
    tree = NerfTree.bake(ToyBlock(), occ, 3)
    return Renderer(tree, tree.occupancy, SamplingConfig(step=float(occ.voxel.min()), max_pivots=2),
                    background=(1.0, 1.0, 1.0))


def textured_background(room_photo):  # noqa: F811
    from drwlc.check.composite import background_crop

    rng = np.random.default_rng(0)
    crops = [background_crop(room_photo, 64, rng, 0.4).astype(np.float64) / 255.0 for _ in range(20)]
    texture = [np.abs(np.diff(c, axis=0)).mean() + np.abs(np.diff(c, axis=1)).mean() for c in crops]
    return crops[int(np.argmax(texture))]


def occluded(image: np.ndarray, box, share: float = 1 / 3) -> tuple[np.ndarray, np.ndarray]:
    """The image with the left `share` of the box covered by a flat magenta occluder, and its mask."""
    x, y, w, h = (int(round(v)) for v in box)
    mask = np.zeros(image.shape[:2], bool)
    mask[y - 2:y + h + 2, x - 2:x + int(round(share * w))] = True
    out = image.copy()
    out[mask] = (200, 60, 190)
    return out, mask


def crop_at(image, box, rays=900):
    bounds = crop_bounds(box, 0.25, INTR.width, INTR.height)
    return crop_level(image / 255.0, bounds, rays, box)


def test_region_jacobian_matches_finite_differences(smooth_renderer):
    image, box = picture(smooth_renderer)
    crop = crop_at(image, box)
    refiner = Refiner(smooth_renderer, config(w_region=1.0))
    r, t = step(*truth_pose(), np.array([0.03, -0.02, 0.04, 0.01, -0.01, 0.02]))  # off the truth
    rgb, alpha, _, j_alpha = refiner.render(r, t, crop, INTR, jacobian=True)
    model = fit_colour_model(crop.image.reshape(-1, 3), rgb, alpha, crop.ring.reshape(-1), crop.shape, region_band=2.0)
    res, jac = region_residuals(alpha, j_alpha, model, crop.shape, 1.0)
    assert np.abs(res).sum() > 0 and model.region[0].max() > 0.9  # a band along the contour, residuals on it
    for k in range(6):
        h = 3e-3  # radians, scene units
        xi = np.zeros(6)
        xi[k] = h
        plus = region_residuals(refiner.render(*step(r, t, xi), crop, INTR, jacobian=False)[1], None, model,
                                crop.shape, 1.0)[0]
        minus = region_residuals(refiner.render(*step(r, t, -xi), crop, INTR, jacobian=False)[1], None, model,
                                 crop.shape, 1.0)[0]
        fd = (plus - minus) / (2 * h)
        cos = float(fd @ jac[:, k] / (np.linalg.norm(fd) * np.linalg.norm(jac[:, k]) + 1e-12))
        ratio = float(np.linalg.norm(jac[:, k]) / (np.linalg.norm(fd) + 1e-12))
        assert cos > 0.98 and 0.9 < ratio < 1.1, (k, cos, ratio)


def test_the_occlusion_mask_finds_an_occluder_and_little_else(renderer):  # noqa: F811
    clean, box = picture(renderer)
    image, mask = occluded(clean, box)
    crop = crop_at(image, box, rays=4000)
    rgb, alpha, _, _ = Refiner(renderer, config()).render(*truth_pose(), crop, INTR, jacobian=False)
    pixels = crop.image.reshape(-1, 3)
    model = fit_colour_model(pixels, rgb, alpha, crop.ring.reshape(-1), crop.shape, occlusion=3.0)
    cols = np.floor(crop.u).astype(int).reshape(-1)
    rows = np.floor(crop.v).astype(int).reshape(-1)
    covered, on = mask[rows, cols], alpha > 0.5
    assert model.occluded[on & covered].mean() > 0.8
    assert model.occluded[on & ~covered].mean() < 0.1
    # Off: nothing masked; and the mask is the same function the model uses.
    assert not occlusion_mask(pixels, rgb, model.background, alpha, 0.0).any()


@pytest.mark.parametrize("kind", ["huber", "cauchy", "tukey"])
def test_m_estimators_are_least_squares_near_zero_and_bound_outliers(kind):
    small, big = np.array([1e-3]), np.array([50.0])
    assert m_cost(small, 1.0, kind) == pytest.approx(0.5e-6, rel=1e-3)
    assert m_weights(small, 1.0, kind)[0] == pytest.approx(1.0, abs=1e-5)
    assert m_weights(big, 1.0, kind)[0] < 0.03        # an outlier loses its weight
    assert m_cost(big, 1.0, kind) < 0.5 * 50.0 ** 2 / 10


def test_the_robust_score_prefers_the_truth_under_an_occluder_and_other_light(renderer, room_photo):  # noqa: F811
    clean, box = picture(renderer, textured_background(room_photo))
    image, _ = occluded(clean, box)
    image = np.clip(image * np.array([0.7, 0.8, 1.1]) + 20, 0, 255)  # another light's colour and level
    crop = crop_at(image, box, rays=4000)
    refiner = Refiner(renderer, config(**ROBUST))
    pixels = crop.image.reshape(-1, 3)
    scores = []
    for xi in ([0.0] * 6, [0.0, 0.0, 0.1, 0.0, 0.0, 0.0], [0.1, 0.0, 0.0, 0.0, 0.0, 0.0], [0, 0, 0, 0.02, 0, 0]):
        rgb, alpha, _, _ = refiner.render(*step(*truth_pose(), np.array(xi, float)), crop, INTR, jacobian=False)
        scores.append(robust_score(pixels, rgb, alpha, crop.ring.reshape(-1), crop.shape, 0.5))
    assert all(0.0 <= s <= 1.0 for s in scores)
    assert scores[0] > max(scores[1:]), scores


def test_the_keep_rule_under_the_robust_score(renderer, room_photo):  # noqa: F811
    image, box = picture(renderer, textured_background(room_photo))
    det = detection(box, 8.0, 6.0)
    kept = Refiner(renderer, config(**ROBUST)).refine(image / 255.0, det, INTR)
    assert kept.refined and kept.score > kept.start_score and kept.score <= 1.0
    # The start's score is the robust score of the unrefined pose at the finest level.
    refiner = Refiner(renderer, config(**ROBUST))
    from drwlc.refine.refiner import detection_pose

    bounds = crop_bounds(det["bbox"], refiner.cfg.margin, INTR.width, INTR.height)
    finest = crop_level(image / 255.0, bounds, refiner.cfg.rays[-1], det["bbox"])
    start = refiner.evaluate(*detection_pose(det, INTR), finest, INTR, refiner.cfg.blur[-1], jacobian=False)
    assert kept.start_score == pytest.approx(start.score)
    # A gain no robust score reaches (it is at most 1): the unrefined pose stays, flagged.
    dropped = Refiner(renderer, config(**ROBUST, min_gain=1.0)).refine(image / 255.0, det, INTR)
    assert not dropped.refined and dropped.start == "detection" and dropped.score == dropped.start_score
    assert np.allclose(dropped.r, detection_pose(det, INTR)[0])


def test_a_third_occluded_on_a_textured_floor_returns_within_a_degree(renderer, room_photo):  # noqa: F811
    clean, box = picture(renderer, textured_background(room_photo))
    image, _ = occluded(clean, box)
    out = Refiner(renderer, config(**ROBUST)).refine(image / 255.0, detection(box, 10.0, 0.0), INTR)
    rot, dth, dph = errors(out)
    assert out.refined and rot < 1.0 and dth < 1.0 and dph < 1.0, (rot, dth, dph)


def test_another_start_replaces_the_detections_only_by_the_switch_margin(renderer):  # noqa: F811
    image, box = picture(renderer)
    # The detection's theta is 180 off: its flipped start is the truth's, and wins on score.
    det = detection(box, 180.0 + 4.0, -3.0)
    cfg = dict(ROBUST, finalist_margin=1.0, flip_start=True, template_starts=0)  # both starts go on to the finer levels
    won = Refiner(renderer, config(**cfg, switch_margin=0.0)).refine(image / 255.0, det, INTR)
    assert won.start == "theta+180" and errors(won)[1] < 1.0
    names = [c["start"] for c in won.scores["candidates"]]
    assert names == ["detection", "theta+180"] and all({"ncc", "robust", "theta"} <= set(c) for c in won.scores["candidates"])
    held = Refiner(renderer, config(**cfg, switch_margin=1.0)).refine(image / 255.0, det, INTR)
    assert held.start == "detection" and errors(held)[1] > 90.0  # no score beats another by 1


def test_under_a_light_from_the_side_on_a_textured_floor_returns_within_a_degree(renderer, room_photo):  # noqa: F811
    """The toy lit from one side: its colours scaled from 0.55 on the left of its box to 1.25 on
    the right (a directional light the rig's baked light lacks), tinted, on the room's crop; with
    the linear gain across the crop (`light_ramp`: with one gain a channel it ends 4.9 deg off)."""
    rgb, alpha = render_pose(renderer, *truth_pose(), INTR)
    _, box = picture(renderer)
    x, _, w, _ = box
    ramp = np.clip(0.55 + 0.7 * (np.arange(64) + 0.5 - x) / w, 0.55, 1.25)[None, :, None]
    lit = np.clip(rgb * ramp * np.array([1.0, 0.9, 0.75]), 0.0, 1.0)
    image = np.clip(lit + (1.0 - alpha[..., None]) * textured_background(room_photo), 0, 1)
    out = Refiner(renderer, config(light_ramp=True)).refine(image, detection(box, 10.0, 0.0), INTR)
    rot, dth, dph = errors(out)
    assert out.refined and rot < 1.0 and dth < 1.0 and dph < 1.0, (rot, dth, dph)


def lit_by(renderer, light: np.ndarray, ambient: float, diffuse: float) -> np.ndarray:
    """The toy at the true pose shaded ambient + diffuse max(0, n . light) (camera frame), its
    normals the tree's own (the density's gradient, not the depth the refiner's fit uses)."""
    r, t = truth_pose()
    uu, vv = np.meshgrid(np.arange(INTR.width) + 0.5, np.arange(INTR.height) + 0.5)
    o, d, _, _ = object_rays(r, t, Crop(uu, vv, None, np.zeros(uu.shape, bool)), INTR)
    out = renderer.render_rays(torch.from_numpy(o).float(), torch.from_numpy(d).float(), (0.0, 0.0, 0.0),
                               normals=True)
    n = out["normals"].detach().numpy().astype(np.float64) @ r.T
    n /= np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-9)
    shade = ambient + diffuse * np.clip(n @ (light / np.linalg.norm(light)), 0.0, None)
    rgb = out["rgb"].detach().numpy().astype(np.float64) * shade[:, None]
    return rgb.reshape(INTR.height, INTR.width, 3), out["alpha"].detach().numpy().reshape(INTR.height, INTR.width)


@pytest.mark.parametrize("light", [(-1.0, -0.3, -0.5), (0.2, -1.0, -0.3)])
def test_under_a_directional_light_the_normals_light_fit_returns_within_a_degree(renderer, room_photo, light):  # noqa: F811
    """A directional light on the toy's faces (the rig baked none: one face dark, another
    bright) on the room's crop: with the light fitted on the render's normals (`light_normals`)
    refinement from a 10-degree start comes back within a degree, where one gain a channel
    stays at the start."""
    rgb, alpha = lit_by(renderer, np.array(light), 0.3, 0.9)
    _, box = picture(renderer)
    image = np.clip(np.clip(rgb, 0, 1) + (1.0 - alpha[..., None]) * textured_background(room_photo), 0, 1)
    found = {name: errors(Refiner(renderer, config(**knobs)).refine(image, detection(box, 10.0, 0.0), INTR))
             for name, knobs in (("affine", {}), ("normals", dict(light_normals=True)))}
    rot, dth, dph = found["normals"]
    assert rot < 1.0 and dth < 1.0 and dph < 1.0, found
    assert found["affine"][0] > 3.0 * rot, found


def test_the_gain_field_fit_recovers_an_ambient_and_directional_light():
    """fit_gain_field on the normals: a per-channel ambient g0 plus light g (any direction, one
    a channel) and an offset, recovered from target = (g0 + n . g) C + b A to the ridge's pull."""
    rng = np.random.default_rng(3)
    n = rng.normal(size=(400, 3))
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    rgb, alpha = rng.uniform(0.1, 0.9, (400, 3)), np.ones(400)
    g0, g, b = np.array([0.8, 0.9, 0.7]), np.array([[0.3, -0.2, 0.1], [0.25, -0.1, 0.1], [0.35, -0.3, 0.0]]), np.array([0.05, 0.0, -0.03])
    gain_true = g0 + n @ g.T
    target = gain_true * rgb + b * alpha[:, None]
    gain, offset = fit_gain_field(target, rgb, alpha, alpha, n, ridge=1e-9)
    assert np.abs(gain - gain_true).max() < 1e-5 and np.abs(offset - b).max() < 1e-5
