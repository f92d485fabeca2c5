"""Backgrounds and held-out test sets: exact labels, disjoint seeds, user folders."""

import json

import numpy as np
import pytest

from drwlc.capture.config import DEFAULT_OBJECT, CaptureConfig
from drwlc.core.errors import InputError
from drwlc.core.io import read_mask, read_rgb, write_png
from drwlc.core.seeds import STREAM_CAPTURE, STREAM_TEST_CLEAN, rng_for
from drwlc.geometry.boxes import mask_to_box
from drwlc.geometry.intrinsics import Intrinsics, intrinsics_from_opencv
from drwlc.geometry.pose6d import Rt_to_pose, project
from drwlc.geometry.viewpoint import angle_error, camera_position, look_at_c2w, viewpoint_to_c2w
from drwlc.sim.backgrounds import BackgroundsConfig, import_backgrounds, make_backgrounds, run_backgrounds
from drwlc.sim.effects import CameraEffects
from drwlc.sim.mesh import object_mesh
from drwlc.sim.rooms import SceneSetConfig
from drwlc.sim.simulator import Simulator
from drwlc.testsets.clean import make_clean_test
from drwlc.testsets.framing import viewpoint_in_object_frame, yaw_matrix
from drwlc.testsets.rooms import make_scenes_test

CFG = SceneSetConfig(size=64)
OBJ = "racecar/racecar.urdf"


@pytest.fixture(scope="module")
def sets(tmp_path_factory):
    out = tmp_path_factory.mktemp("sets")
    make_clean_test(CFG, 6, out / "clean", OBJ)
    make_scenes_test(CFG, 6, out / "scenes", OBJ, CameraEffects())
    make_backgrounds(CFG, 4, out / "bg", OBJ, CameraEffects())
    return out


@pytest.mark.parametrize("name", ["clean", "scenes"])
def test_boxes_are_the_exact_boxes_of_the_visible_mask(sets, name):
    doc = json.loads((sets / name / "annotations.json").read_text())
    assert len(doc["images"]) == 6 and len(doc["annotations"]) == 6
    for img, ann in zip(doc["images"], doc["annotations"]):
        mask = read_mask(sets / name / img["mask_file"])
        assert ann["bbox"] == mask_to_box(mask)
        assert 0 <= ann["theta"] < 360 and 0 <= ann["phi"] <= 90
        assert 0.85 * CFG.radius - 1e-9 <= ann["gamma"] <= 1.15 * CFG.radius + 1e-9
        assert read_rgb(sets / name / img["file_name"]).shape == (64, 64, 3)


def test_scenes_are_cluttered_and_partly_occluded_at_most_to_the_limit(sets):
    doc = json.loads((sets / "scenes" / "annotations.json").read_text())
    for img, ann in zip(doc["images"], doc["annotations"]):
        rgb = read_rgb(sets / "scenes" / img["file_name"])
        assert (rgb > 245).all(-1).mean() < 0.5  # not the white backdrop
        assert 0.4 <= ann["visible_fraction"] <= 1.0


def test_backgrounds_have_no_object_and_vary(sets):
    imgs = [read_rgb(p) for p in sorted((sets / "bg").glob("*.png"))]
    assert len(imgs) == 4 and imgs[0].shape == (64, 64, 3)
    assert not np.array_equal(imgs[0], imgs[1])


def test_viewpoint_label_in_object_frame_matches_the_pixels():
    # An object turned by yaw and moved, seen from a camera placed by (theta, phi, gamma)
    # in the object's frame, looks exactly like the untransformed object seen from the rig.
    theta, phi, gamma, yaw = 75.0, 35.0, 1.2, 130.0
    centre = np.array([0.4, -0.3, 0.0])
    with Simulator(DEFAULT_OBJECT) as sim:
        centre[2] = sim.center[2]
        eye = centre + yaw_matrix(yaw) @ camera_position(theta, phi, gamma)
        c2w = look_at_c2w(eye, centre)
        assert viewpoint_in_object_frame(c2w, centre, yaw) == pytest.approx((theta, phi, gamma))
        sim.set_object_pose(centre, yaw)
        moved = sim.render_world(c2w, 64, 40.0)["seg"] == sim.object_id
        sim.set_object_pose(sim.center, 0.0)
        reference = sim.render(viewpoint_to_c2w(theta, phi, gamma), 64, 40.0)["mask"]
    assert (moved ^ reference).sum() <= 0.02 * reference.sum()


def test_random_streams_are_disjoint():
    a = rng_for(0, STREAM_CAPTURE).random(100)
    b = rng_for(0, STREAM_TEST_CLEAN).random(100)
    assert not np.intersect1d(a, b).size


def test_background_folder_import(tmp_path):
    (tmp_path / "in").mkdir()
    write_png(tmp_path / "in" / "a.png", np.zeros((30, 50, 3), np.uint8))
    write_png(tmp_path / "in" / "b.png", np.zeros((300, 200, 3), np.uint8))
    import_backgrounds(tmp_path / "in", tmp_path / "out")
    shapes = sorted(read_rgb(p).shape for p in (tmp_path / "out").glob("*.png"))
    assert shapes == [(30, 50, 3), (300, 200, 3)]


def test_empty_or_missing_background_folder_is_an_error(tmp_path):
    (tmp_path / "empty").mkdir()
    (tmp_path / "empty" / "README.md").write_text("no images")
    with pytest.raises(InputError, match="empty: background folder has no images"):
        run_backgrounds(BackgroundsConfig(source="folder", folder=str(tmp_path / "empty")), CaptureConfig(),
                        tmp_path / "transforms.json", tmp_path / "out")
    with pytest.raises(InputError, match="not found"):
        run_backgrounds(BackgroundsConfig(source="folder", folder=str(tmp_path / "nope")), CaptureConfig(),
                        tmp_path / "transforms.json", tmp_path / "out")
    assert not (tmp_path / "out").exists()


# ---- exact 6-DoF ground truth (R, t, K) ------------------------------------------------------


def _pose(img, ann):
    intr = intrinsics_from_opencv(img["K"], img["width"], img["height"])
    return np.reshape(ann["R"], (3, 3)), np.asarray(ann["t"]), intr


@pytest.mark.parametrize("name", ["clean", "scenes"])
def test_pose_ground_truth_is_the_viewpoint_exactly(sets, name):
    doc = json.loads((sets / name / "annotations.json").read_text())
    for img, ann in zip(doc["images"], doc["annotations"]):
        r, t, intr = _pose(img, ann)
        assert intr == Intrinsics.from_fov(CFG.size, CFG.fov_deg)
        assert np.allclose(r.T @ r, np.eye(3), atol=1e-12) and np.linalg.det(r) == pytest.approx(1.0)
        p = Rt_to_pose(r, t, intr)
        assert angle_error(float(p["theta"]), ann["theta"]) < 1e-7
        assert float(p["phi"]) == pytest.approx(ann["phi"], abs=1e-7)
        assert float(p["gamma"]) == pytest.approx(ann["gamma"], abs=1e-12)
        if name == "clean":  # centred, upright: the object's centre on the principal point, no roll
            assert (float(p["u"]), float(p["v"])) == pytest.approx((intr.cx, intr.cy))
            assert float(p["roll"]) == pytest.approx(0.0, abs=1e-7)


@pytest.mark.parametrize("name", ["clean", "scenes"])
def test_pose_ground_truth_matches_the_pixels(sets, name):
    # The object's mesh drawn with the annotated R, t and K covers the simulator's mask.
    mesh = object_mesh(OBJ)
    doc = json.loads((sets / name / "annotations.json").read_text())
    for img, ann in zip(doc["images"], doc["annotations"]):
        r, t, intr = _pose(img, ann)
        drawn = mesh.silhouette(r, t, intr)
        mask = read_mask(sets / name / img["mask_file"])
        assert (drawn & mask).sum() >= 0.98 * mask.sum()  # every visible pixel is drawn (measured: all)
        if name == "clean":  # nothing occludes it: the same silhouette
            assert (drawn & mask).sum() / (drawn | mask).sum() > 0.85  # measured 0.91-0.97 at 64 px
        # The rig centre (the object frame's origin) projects inside the object's full box.
        u, v = project(t, intr)
        x, y, w, h = ann.get("amodal_bbox", ann["bbox"])
        assert x <= u <= x + w and y <= v <= y + h


@pytest.fixture(scope="module")
def shadows(tmp_path_factory):
    from drwlc.testsets.rooms import make_shadows_test

    out = tmp_path_factory.mktemp("shadows")
    make_shadows_test(CFG, 6, out / "shadows", OBJ, CameraEffects())
    return out / "shadows"


def test_shadows_set_ground_truth_is_the_simulators(shadows):
    from drwlc.geometry.intrinsics import Intrinsics
    from drwlc.geometry.pose6d import Rt_to_pose
    from drwlc.geometry.viewpoint import angle_error
    from drwlc.testsets.framing import wide_view

    doc = json.loads((shadows / "annotations.json").read_text())
    assert len(doc["images"]) == len(doc["annotations"]) == 6
    intr = Intrinsics.from_fov(CFG.size, CFG.fov_deg)
    for img, ann in zip(doc["images"], doc["annotations"]):
        mask = read_mask(shadows / img["mask_file"])
        assert ann["bbox"] == mask_to_box(mask)            # the box of the visible pixels
        assert 0.4 <= ann["visible_fraction"] <= 1.0       # of the whole silhouette, in the frame or not
        pose = Rt_to_pose(np.reshape(ann["R"], (3, 3)), np.asarray(ann["t"]), intr)
        assert angle_error(float(pose["theta"]), ann["theta"]) < 1e-6 and abs(float(pose["phi"]) - ann["phi"]) < 1e-6
        assert -1.0 <= ann["light_elevation_deg"] <= 81.0
    assert wide_view(64, 40.0)[0] == 128 and np.isclose(np.tan(np.radians(wide_view(64, 40.0)[1]) / 2),
                                                          2 * np.tan(np.radians(20.0)))


def test_distractors_are_never_the_object(shadows):
    from drwlc.sim.rooms import SceneBuilder

    with Simulator("duck_vhacd.urdf") as sim:
        names = [u for u, _ in SceneBuilder(sim, exclude="duck_vhacd.urdf").distractors]
    assert names and "duck_vhacd.urdf" not in names
