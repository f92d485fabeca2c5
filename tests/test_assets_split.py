"""The assets split (drwlc/sim/assets.py): training and evaluation never share a source of appearance,
and the held-out sets built from the evaluation part have exact labels."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pybullet_data

from drwlc.core.io import read_gray
from drwlc.geometry.pose6d import c2w_to_Rt
from drwlc.sim.assets import (
    EVAL_ASSETS,
    EVAL_CAMERA_EFFECTS,
    EVAL_LIGHTS,
    TRAIN_ASSETS,
    TRAIN_CAMERA_EFFECTS,
    TRAIN_LIGHTS,
    package_photo,
    same_object,
)
from drwlc.sim.effects import EvalCameraEffects
from drwlc.sim.rooms import SceneSetConfig
from drwlc.testsets.photos import PHOTOS, make_photos_test
from drwlc.testsets.rooms import make_rooms_heldout_test

ROOT = Path(pybullet_data.getDataPath())
OBJ = "racecar/racecar.urdf"


def test_train_and_eval_parts_share_no_file_mesh_light_or_camera_effect():
    train_files = set(TRAIN_ASSETS.textures) | set(TRAIN_ASSETS.floor_patterns)
    eval_files = set(EVAL_ASSETS.textures) | set(EVAL_ASSETS.floor_patterns)
    assert not train_files & eval_files
    train_bodies = [u for u, _ in TRAIN_ASSETS.furniture + TRAIN_ASSETS.distractors]
    eval_bodies = [u for u, _ in EVAL_ASSETS.furniture + EVAL_ASSETS.distractors]
    for u in eval_bodies:
        assert not any(same_object(u, t) for t in train_bodies), u  # no shared file name or visual mesh
    assert not set(TRAIN_LIGHTS) & set(EVAL_LIGHTS)
    assert not set(TRAIN_CAMERA_EFFECTS) & set(EVAL_CAMERA_EFFECTS)
    # The package photographs are evaluation-only: the training part has none.
    assert TRAIN_ASSETS.package_textures == () and set(EVAL_ASSETS.package_textures).isdisjoint(PHOTOS)


def test_every_asset_of_both_parts_exists_and_every_package_photo_loads():
    for part in (TRAIN_ASSETS, EVAL_ASSETS):
        for f in part.textures + part.floor_patterns:
            assert (ROOT / f).is_file(), f
        for u, _ in part.furniture + part.distractors:
            assert (ROOT / u).is_file(), u
    for name in EVAL_ASSETS.package_textures + PHOTOS:
        image = package_photo(name)
        assert image.ndim == 3 and image.shape[2] == 3 and image.dtype == np.uint8 and min(image.shape[:2]) >= 128


def test_no_training_module_reads_the_evaluation_part():
    # The backgrounds and Checking's composites are training inputs: they must not name the
    # evaluation assets, the package photographs, or the evaluation camera.
    package = Path(__file__).resolve().parents[1] / "drwlc"
    forbidden = ("EVAL_ASSETS", "package_photo", "EvalCameraEffects", "skimage", "eval_lighting")
    training = ("check", "composite", "croppose", "detr", "nerf", "watch", "labels", "training")
    for path in [*(p for name in training for p in (package / name).rglob("*.py")), package / "sim" / "backgrounds.py"]:
        text = path.read_text()
        assert not any(word in text for word in forbidden), path
    backgrounds = (package / "sim" / "backgrounds.py").read_text()
    assert "EVAL" not in backgrounds and "SceneBuilder(sim, exclude=object_urdf, scale=k)" in backgrounds


def test_eval_camera_effects_are_deterministic_for_a_seed():
    rgb = np.random.default_rng(0).integers(0, 255, (32, 32, 3), dtype=np.uint8)
    a = EvalCameraEffects(chance=1.0).apply(rgb, np.random.default_rng(3))
    b = EvalCameraEffects(chance=1.0).apply(rgb, np.random.default_rng(3))
    assert np.array_equal(a, b) and not np.array_equal(a, rgb)


def _check_labels(folder: Path, expect_occluded: bool):
    labels = json.loads((folder / "annotations.json").read_text())
    assert labels["images"] and len(labels["annotations"]) == len(labels["images"])
    occluded = 0
    for im, ann in zip(labels["images"], labels["annotations"]):
        mask = read_gray(folder / im["mask_file"], "mask") > 127
        ys, xs = np.nonzero(mask)
        assert ann["bbox"] == [float(xs.min()), float(ys.min()), float(xs.max() - xs.min() + 1),
                               float(ys.max() - ys.min() + 1)]
        r = np.array(ann["R"]).reshape(3, 3)
        assert np.allclose(r @ r.T, np.eye(3), atol=1e-6) and 0 <= ann["theta"] < 360 and 0 <= ann["phi"] <= 90
        occluded += ann["visible_fraction"] < 1.0
    assert occluded > 0 or not expect_occluded


def test_photos_set_has_exact_boxes_of_the_visible_object(tmp_path):
    cfg = SceneSetConfig(size=64, fov_deg=40.0, radius=1.3, seed=5)
    make_photos_test(cfg, 12, tmp_path / "photos", OBJ)
    _check_labels(tmp_path / "photos", expect_occluded=True)


def test_rooms_heldout_set_has_exact_boxes(tmp_path):
    cfg = SceneSetConfig(size=48, fov_deg=40.0, radius=1.3, seed=5)
    make_rooms_heldout_test(cfg, 6, tmp_path / "rooms_heldout", OBJ)
    _check_labels(tmp_path / "rooms_heldout", expect_occluded=False)


def test_photos_pose_is_the_camera_of_the_render():
    # A viewpoint-only camera through the origin: the annotation's R, t are c2w_to_Rt of it.
    from drwlc.geometry.viewpoint import viewpoint_to_c2w
    from drwlc.testsets.framing import object_to_camera

    c2w = viewpoint_to_c2w(30.0, 40.0, 1.3)
    r, t = object_to_camera(c2w, np.zeros(3), 0.0)
    r0, t0 = c2w_to_Rt(c2w)
    assert np.allclose(r, r0) and np.allclose(t, t0)
