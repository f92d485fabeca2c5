"""The crop pose model on a toy NerfTree: a crop's own camera is exact, PnP on exact coordinates
recovers the pose with its roll, the symmetry-aware loss and targets, training, the saved model,
and refinement starting from the crop pose."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
import torch
from test_refine import INTR as REFINE_INTR
from test_refine import block_renderer, config, detection, picture, truth_pose

from drwlc.composite.occluders import occluder_mask
from drwlc.core.config import from_params
from drwlc.core.errors import InputError
from drwlc.croppose.augment import composite
from drwlc.croppose.config import CropPoseConfig
from drwlc.croppose.loss import canonical_points, coord_loss, grid_targets, symmetry_turns
from drwlc.croppose.model import CoordNet
from drwlc.croppose.pnp import CropPose, CropPoseEstimator, cut_crop, save_model, solve_pnp
from drwlc.croppose.train import object_extent, train
from drwlc.croppose.views import CropWindow, PoseDistribution, crop_window, render_cameras, render_crops
from drwlc.geometry.boxes import mask_to_box
from drwlc.geometry.intrinsics import Intrinsics
from drwlc.geometry.pose6d import Rt_to_pose, pose_to_Rt, rotation_about, rotation_error_deg
from drwlc.refine import Refiner

IMAGE = Intrinsics(160, 120, 150.0, 150.0, 80.0, 60.0)


@pytest.fixture(scope="module")
def renderer():
    return block_renderer(background=None)


def on_white(rgb, alpha):
    return np.clip(rgb + (1.0 - alpha[..., None]), 0, 1)


def test_a_crop_rendered_in_its_own_camera_is_the_crop_of_the_image(renderer):
    r, t = pose_to_Rt(40.0, 25.0, 1.4, 20.0, 100.0, 50.0, IMAGE)
    rgb, alpha, _ = render_cameras(renderer, [(r, t)], [IMAGE])
    image = np.round(on_white(rgb[0], alpha[0]) * 255).astype(np.uint8)
    box = mask_to_box(alpha[0] > 0.5)
    window = crop_window(box, 0.15)

    def gap(w: CropWindow, size: int) -> float:
        cut = cut_crop(image, w, size) / 255.0
        own_rgb, own_alpha, _ = render_cameras(renderer, [(r, t)], [w.camera(IMAGE, size)])
        return float(np.abs(cut - on_white(own_rgb[0], own_alpha[0])).max())

    # A window of whole pixels at the image's own scale: the crop's camera sees the image's pixels.
    exact = CropWindow(float(math.floor(box[0])), float(math.floor(box[1])), 32.0)
    assert gap(exact, 32) < 0.01
    # The crop's camera is not the camera of a crop 1 px off: the check can fail.
    cut = cut_crop(image, CropWindow(exact.x0 + 1.0, exact.y0, 32.0), 32) / 255.0
    own_rgb, own_alpha, _ = render_cameras(renderer, [(r, t)], [exact.camera(IMAGE, 32)])
    assert np.abs(cut - on_white(own_rgb[0], own_alpha[0])).max() > 0.1
    # Shrunk 2.3x (area-averaged) it agrees with the point-sampled render but at the edges.
    shrunk = cut_crop(image, window, 32) / 255.0
    own_rgb, own_alpha, _ = render_cameras(renderer, [(r, t)], [window.camera(IMAGE, 32)])
    assert np.abs(shrunk - on_white(own_rgb[0], own_alpha[0])).mean() < 0.03


def test_pnp_on_exact_correspondences_recovers_the_pose_and_its_roll(renderer):
    r, t = pose_to_Rt(130.0, 35.0, 1.3, 30.0, 60.0, 70.0, IMAGE)
    rgb, alpha, _ = render_cameras(renderer, [(r, t)], [IMAGE])
    window = crop_window(mask_to_box(alpha[0] > 0.5), 0.15)
    _, crop_alpha, points = render_cameras(renderer, [(r, t)], [window.camera(IMAGE, 32)])
    share, mean = grid_targets(crop_alpha, points)
    found = solve_pnp(share[0], mean[0].astype(np.float64), window, 32, IMAGE, CropPoseConfig())
    assert found is not None and found.inliers >= 0.9 * found.points
    assert rotation_error_deg(found.r, r) < 1.0
    assert np.linalg.norm(found.t - t) < 0.02 * np.linalg.norm(t)
    assert abs(float(Rt_to_pose(found.r, found.t, IMAGE)["roll"]) - 30.0) < 1.0


def test_too_few_confident_cells_give_no_pose():
    prob = np.zeros((16, 16))
    prob[:2, :3] = 0.9  # 6 cells, under min_points
    assert solve_pnp(prob, np.zeros((16, 16, 3)), CropWindow(0, 0, 32), 32, IMAGE, CropPoseConfig()) is None


def test_the_coordinate_loss_of_a_symmetric_object_is_the_least_over_its_turns():
    g = torch.Generator().manual_seed(0)
    target = torch.rand(2, 4, 4, 3, generator=g) * 2 - 1
    share = torch.ones(2, 4, 4)
    turned = torch.einsum("ij,bhwj->bhwi", symmetry_turns(2)[1], target)  # the other of 2-fold's answers
    logits = torch.full((2, 4, 4), 10.0)
    _, two_fold = coord_loss(logits, turned.permute(0, 3, 1, 2), share, target, symmetry_turns(2), 1.0, 1.0)
    _, plain = coord_loss(logits, turned.permute(0, 3, 1, 2), share, target, symmetry_turns(None), 1.0, 1.0)
    assert two_fold["coords"] < 1e-5 < 0.1 < plain["coords"]
    assert len(symmetry_turns(4)) == 4 and len(symmetry_turns("continuous")) == 1


def test_canonical_points_see_every_crop_from_azimuth_zero():
    r, t = pose_to_Rt(70.0, 20.0, 1.3, 0.0, 80.0, 60.0, IMAGE)
    centre = -r.T @ t
    out = canonical_points(centre[None, None], r[None], t[None])[0, 0]
    assert abs(out[1]) < 1e-9 < out[0] and math.isclose(out[2], centre[2])
    assert np.allclose(np.linalg.norm(out[:2]), np.linalg.norm(centre[:2]))


def test_grid_targets_average_the_visible_points_of_each_cell():
    visible = np.zeros((1, 4, 4), np.float32)
    visible[0, :2, :2] = [[1, 1], [1, 0]]
    points = np.zeros((1, 4, 4, 3), np.float32)
    points[0, :2, :2, 0] = [[1, 2], [3, 9]]  # 9 is hidden
    share, mean = grid_targets(visible, points)
    assert share[0, 0, 0] == 0.75 and mean[0, 0, 0, 0] == pytest.approx(2.0) and share[0, 1, 1] == 0


def test_an_occluder_hides_part_of_the_object_and_the_targets_say_so(renderer):
    crops = render_crops(renderer, PoseDistribution((1.0, 1.5), 30.0), np.random.default_rng(0), 4, 32, 0.15, 0.3)
    cfg = CropPoseConfig(occluder=1.0, procedural=1.0)
    rng = np.random.default_rng(1)
    for rgb, alpha in zip(crops.rgb, crops.alpha):
        image, visible = composite(rgb, alpha, [], rng, cfg)
        assert image.dtype == np.uint8 and image.shape == (32, 32, 3)
        assert visible.sum() < alpha.sum()
    assert occluder_mask(32, np.zeros((32, 32)), rng).sum() == 0


def test_training_lowers_the_loss_and_the_saved_model_predicts_the_same(renderer, tmp_path):
    cfg = CropPoseConfig(size=16, channels=[8, 16], steps=60, batch_size=8, lr=3e-3, warmup_steps=5, log_every=10,
                         occluder=0.0, noise=0.0)
    crops = render_crops(renderer, PoseDistribution((1.0, 1.5), 30.0), np.random.default_rng(0), 24, 16, 0.15, 0.3)
    data = {k: getattr(crops, k) for k in ("rgb", "alpha", "points", "r", "t")}
    centre, scale, _ = object_extent(renderer)
    points = ((crops.points - centre) / scale * (crops.alpha[..., None] > 1e-4)).astype(np.float32)
    torch.manual_seed(0)
    model = CoordNet(cfg.channels)
    history = train(model, data, points, [], symmetry_turns(None), cfg, progress=False)
    assert history[-1]["coords"] < 0.7 * history[0]["coords"] and history[-1]["mask"] < history[0]["mask"]
    save_model(tmp_path / "model.pt", model, centre, scale, cfg)
    loaded = CropPoseEstimator.load(tmp_path / "model.pt")
    inputs = np.round(on_white(crops.rgb[:3], crops.alpha[:3]) * 255).astype(np.uint8)
    mine = CropPoseEstimator(model, centre, scale, cfg).predict(inputs)
    theirs = loaded.predict(inputs)
    assert np.allclose(mine[0], theirs[0]) and np.allclose(mine[1], theirs[1])


def test_a_checkpoint_of_another_kind_is_refused(tmp_path):
    torch.save({"format": "something-else"}, tmp_path / "model.pt")
    with pytest.raises(InputError, match="not a crop pose model"):
        CropPoseEstimator.load(tmp_path / "model.pt")


def test_a_crop_size_the_network_cannot_halve_is_refused():
    with pytest.raises(InputError, match=r"crop_pose\.size=40 must be a multiple of 2\^len\(channels\) = 16"):
        from_params(CropPoseConfig, {"size": 40}, "crop_pose")


class TruePose:
    """A crop pose model that always answers the toy's true pose."""

    def pose(self, image, box, intr):
        r, t = truth_pose()
        return CropPose(r, t, 100, 100)


@pytest.fixture(scope="module")
def white_renderer():
    return block_renderer()


def test_refinement_starts_from_the_crop_pose_when_the_detection_is_far_off(white_renderer):
    image, box = picture(white_renderer)
    det = detection(box, dtheta=110.0, dphi=15.0)  # a regression no start of its own brings back
    cfg = config(template_starts=0)
    out = Refiner(white_renderer, cfg, TruePose()).refine(image / 255.0, det, REFINE_INTR)
    r, _ = truth_pose()
    assert out.refined and out.start == "crop" and rotation_error_deg(out.r, r) < 1.0
    assert np.allclose(np.reshape(out.as_result()["crop_R"], (3, 3)), r)
    without = Refiner(white_renderer, dataclasses.replace(cfg, crop_start="none"), TruePose()).refine(
        image / 255.0, det, REFINE_INTR)
    assert without.start != "crop" and "crop_R" not in without.as_result()
    assert rotation_error_deg(without.r, r) > 20.0


def test_rotation_about_z_turns_the_turns():
    assert np.allclose(symmetry_turns(4)[1].numpy(), rotation_about(np.array([0.0, 0.0, 1.0]), math.pi / 2), atol=1e-6)
