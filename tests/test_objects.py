"""Any object: the rig sized to it (capture.radius auto, recorded once), rooms and test sets
following the rig, distractors never the object, symmetric objects scored modulo their symmetry,
and learn's pose code referred to the rig radius."""

from __future__ import annotations

import json

import numpy as np
import pybullet
import pytest

from drwlc.capture.config import CaptureConfig
from drwlc.capture.stage import run_capture
from drwlc.core.config import from_params
from drwlc.core.errors import InputError
from drwlc.evaluation.metrics import SYMMETRY_METRIC_NAMES, pose_metrics, score
from drwlc.formats.transforms_json import read_transforms, rig_geometry
from drwlc.geometry.boxes import mask_to_box
from drwlc.geometry.pose6d import rotation_about
from drwlc.geometry.symmetry import symmetric_rotation_error_deg, symmetric_theta_error
from drwlc.geometry.viewpoint import rig_viewpoints
from drwlc.sim.assets import DISTRACTORS, same_object
from drwlc.sim.rooms import SceneBuilder
from drwlc.sim.simulator import Simulator

DUCK = "duck_vhacd.urdf"


def _auto(obj: str, **extra) -> CaptureConfig:
    return from_params(CaptureConfig, {"radius": "auto", "object": obj, **extra}, "capture")


def _largest_side_shares(obj: str, radius: float, size: int = 48) -> tuple[list[float], bool]:
    """The box's longer side as a share of the image over a few rig views, and whether any
    view's mask touches the border."""
    with Simulator(obj) as sim:
        _, masks = sim.render_viewpoints(rig_viewpoints(radius)[::6], size, 40.0)
    touches = any(m[0].any() or m[-1].any() or m[:, 0].any() or m[:, -1].any() for m in masks)
    return [max(mask_to_box(m)[2:]) / size for m in masks], touches


def test_auto_radius_sizes_the_rig_to_the_object():
    with Simulator("racecar/racecar.urdf") as car, Simulator(DUCK) as duck:
        car_b, duck_b = car.bounding_radius, duck.bounding_radius
    car_r, duck_r = _auto("racecar/racecar.urdf").rig_radius(car_b), _auto(DUCK).rig_radius(duck_b)
    assert (car_b, duck_b) == pytest.approx((0.286, 0.070), abs=0.001)  # bounding spheres 28.6 cm and 7.0 cm
    assert car_r == pytest.approx(1.3, rel=0.01)          # the demo object's radius, near today's explicit value
    assert duck_r / car_r == pytest.approx(duck_b / car_b)
    assert _auto(DUCK, fill=0.3).rig_radius(0.1) == pytest.approx(2 * _auto(DUCK, fill=0.6).rig_radius(0.1))
    assert from_params(CaptureConfig, {"radius": 2.5}, "capture").rig_radius(0.07) == 2.5
    # At its auto radius the duck fills the image as the racecar does, and never leaves it.
    car_share, car_out = _largest_side_shares("racecar/racecar.urdf", car_r)
    duck_share, duck_out = _largest_side_shares(DUCK, duck_r)
    assert not car_out and not duck_out
    assert 0.3 < np.median(duck_share) < 0.6 and 0.3 < np.median(car_share) < 0.6
    small, _ = _largest_side_shares(DUCK, 1.3)            # what the fixed radius gave it
    assert np.median(small) < 0.12


@pytest.mark.parametrize("params, message", [
    ({"radius": "big"}, "capture.radius='big' must be a number in .0.1, 100. .scene units. or auto"),
    ({"radius": 0.01}, "capture.radius=0.01 must be"),
    ({"radius": True}, "capture.radius=True must be"),
    ({"symmetry": "round"}, "capture.symmetry='round' must be null, an integer"),
    ({"symmetry": 0}, "capture.symmetry=0 must be"),
    ({"symmetry": 2.5}, "capture.symmetry=2.5 must be"),
    ({"fill": 1.5}, "capture.fill=1.5 must be"),
])
def test_bad_radius_and_symmetry_are_named(params, message):
    with pytest.raises(InputError, match=message):
        from_params(CaptureConfig, params, "capture")
    assert from_params(CaptureConfig, {"symmetry": 4}, "capture").symmetry == 4
    assert from_params(CaptureConfig, {"symmetry": "continuous"}, "capture").symmetry == "continuous"


@pytest.fixture(scope="module")
def duck_capture(tmp_path_factory):
    out = tmp_path_factory.mktemp("duck")
    run_capture(_auto(DUCK, size=32, heldout_views=3), out / "rig", out / "rig_gt", out / "heldout", out / "sheet.png")
    return out


def test_the_capture_resolves_the_radius_once_and_records_it(duck_capture):
    doc = json.loads((duck_capture / "rig" / "transforms.json").read_text())
    with Simulator(DUCK) as sim:
        expected = _auto(DUCK).rig_radius(sim.bounding_radius)
        assert doc["object_radius"] == pytest.approx(sim.bounding_radius)
    assert doc["rig_radius"] == pytest.approx(expected)
    assert rig_geometry(duck_capture / "rig" / "transforms.json") == pytest.approx((expected, 40.0))
    for folder in ("rig", "heldout"):
        distances = [f.viewpoint[2] for f in read_transforms(duck_capture / folder / "transforms.json").frames]
        assert np.allclose(distances, expected)


def test_test_sets_and_backgrounds_follow_the_recorded_radius(duck_capture, tmp_path):
    from drwlc.sim.backgrounds import BackgroundsConfig, run_backgrounds
    from drwlc.testsets.config import TestsetsConfig
    from drwlc.testsets.stage import run_testsets

    rig = duck_capture / "rig" / "transforms.json"
    radius = rig_geometry(rig)[0]
    cfg = from_params(TestsetsConfig, {"clean_count": 3, "scenes_count": 2, "shadows_count": 0, "photos_count": 0,
                                       "rooms_heldout_count": 0, "photos_scales_count": 0, "size": 48, "bop": False},
                      "testsets")
    # capture.radius in params is ignored downstream: the rig's recorded radius counts.
    run_testsets(cfg, from_params(CaptureConfig, {"object": DUCK, "radius": 9.0}, "capture"), rig, tmp_path / "test")
    for name in ("clean", "scenes"):
        doc = json.loads((tmp_path / "test" / name / "annotations.json").read_text())
        gammas = [a["gamma"] for a in doc["annotations"]]
        assert all(0.85 * radius - 1e-6 <= g <= 1.15 * radius + 1e-6 for g in gammas), (name, gammas, radius)
        assert all(max(a["bbox"][2:]) > 8 for a in doc["annotations"])  # a duck seen, not a speck
    run_backgrounds(from_params(BackgroundsConfig, {"count": 2, "size": 32}, "backgrounds"),
                    from_params(CaptureConfig, {"object": DUCK}, "capture"), rig, tmp_path / "bg")
    assert len(list((tmp_path / "bg").glob("*.png"))) == 2


def test_test_sets_drawn_on_two_processes_are_the_same_bytes(duck_capture, tmp_path):
    from drwlc.testsets.config import TestsetsConfig
    from drwlc.testsets.stage import run_testsets

    rig = duck_capture / "rig" / "transforms.json"
    capture = from_params(CaptureConfig, {"object": DUCK}, "capture")
    trees = {}
    for workers in (1, 2):
        cfg = from_params(TestsetsConfig, {"clean_count": 2, "scenes_count": 2, "shadows_count": 1,
                                           "photos_count": 1, "rooms_heldout_count": 1, "photos_scales_count": 1,
                                           "size": 32, "bop": False}, "testsets")
        out = tmp_path / f"w{workers}"
        run_testsets(cfg, capture, rig, out, workers=workers)
        trees[workers] = {p.relative_to(out): p.read_bytes() for p in sorted(out.rglob("*")) if p.is_file()}
    assert len(trees[1]) > 10 and {p.parts[0] for p in trees[1]} >= {"clean", "scenes", "shadows", "photos",
                                                                       "rooms_heldout"}
    assert trees[1] == trees[2]


def _room_positions(scale: float) -> np.ndarray:
    with Simulator("racecar/racecar.urdf") as sim:
        builder = SceneBuilder(sim, scale=scale)
        builder.build_room(np.random.default_rng(5), keep_clear=np.array([0.2, -0.1, 0.1]))
        return np.array([pybullet.getBasePositionAndOrientation(b, physicsClientId=sim.client)[0]
                         for b in builder.bodies])


def test_rooms_scale_with_the_rig():
    base, double = _room_positions(1.0), _room_positions(2.0)
    assert base.shape == double.shape and len(base) > 6
    # Everything in the room is placed about the origin at twice the distance (the keep-clear
    # point stays where it is, so only the room's own geometry is compared: walls, floor, ceiling).
    assert np.allclose(double[:6], 2.0 * base[:6])


def test_objects_stand_on_the_floor():
    with Simulator("racecar/racecar.urdf") as car, Simulator("a1/a1.urdf") as a1:
        assert car.resting_height == pytest.approx(car.center[2])   # as loaded: its wheels touch z = 0
        assert a1.center[2] - a1.extent[2] / 2 < -0.3                  # the robot's legs hang below its base
        assert a1.resting_height == pytest.approx(a1.extent[2] / 2)    # lifted onto the floor


def test_distractors_never_show_the_object():
    assert same_object("teddy_large.urdf", "teddy_vhacd.urdf")       # one mesh, two sizes
    assert not same_object("racecar/racecar.urdf", "r2d2.urdf")
    with Simulator("racecar/racecar.urdf") as sim:
        names = {u for u, _ in SceneBuilder(sim, exclude="teddy_large.urdf").distractors}
        everything = {u for u, _ in SceneBuilder(sim).distractors}
        assert "teddy_vhacd.urdf" in everything and "teddy_vhacd.urdf" not in names
        # The racecar shares nothing with the distractors: its rooms are drawn from the full list.
        assert {u for u, _ in SceneBuilder(sim, exclude="racecar/racecar.urdf").distractors} == everything
    assert len(everything) <= len(DISTRACTORS)


def test_theta_error_modulo_the_symmetry():
    pred, true = np.array([95.0, 181.0, 10.0]), np.array([2.0, 0.0, 350.0])
    assert symmetric_theta_error(pred, true, None) == pytest.approx([93.0, 179.0, 20.0])
    assert symmetric_theta_error(pred, true, 4) == pytest.approx([3.0, 1.0, 20.0])
    assert symmetric_theta_error(pred, true, 2) == pytest.approx([87.0, 1.0, 20.0])
    assert symmetric_theta_error(pred, true, "continuous") == pytest.approx([0.0, 0.0, 0.0])
    assert symmetric_theta_error(pred, true, 1) == pytest.approx([93.0, 179.0, 20.0])


def test_rotation_error_modulo_the_symmetry():
    z, x = np.array([0.0, 0.0, 1.0]), np.array([1.0, 0.0, 0.0])
    truth = rotation_about(np.array([0.3, -0.5, 0.8]) / np.linalg.norm([0.3, -0.5, 0.8]), 0.7)
    turned = truth @ rotation_about(z, np.radians(90.0))            # the object turned a quarter about its up axis
    tilted = turned @ rotation_about(x, np.radians(10.0))
    assert symmetric_rotation_error_deg(turned, truth, None) == pytest.approx(90.0)
    assert symmetric_rotation_error_deg(turned, truth, 4) == pytest.approx(0.0, abs=1e-6)
    assert symmetric_rotation_error_deg(turned, truth, 2) == pytest.approx(90.0)
    assert symmetric_rotation_error_deg(tilted, truth, 4) == pytest.approx(10.0)
    assert symmetric_rotation_error_deg(tilted, truth, "continuous") == pytest.approx(10.0)
    quarter_off = truth @ rotation_about(z, np.radians(37.0))
    assert symmetric_rotation_error_deg(quarter_off, truth, "continuous") == pytest.approx(0.0, abs=1e-6)


def _one_object(theta_true: float, theta_pred: float, rotation_offset_deg: float = 0.0):
    r = rotation_about(np.array([0.0, 0.0, 1.0]), np.radians(20.0))
    labels = {"images": [{"id": 1, "width": 64, "height": 64}], "categories": [{"id": 1, "name": "object"}],
              "annotations": [{"id": 1, "image_id": 1, "category_id": 1, "bbox": [10, 10, 20, 20], "theta": theta_true,
                               "phi": 30.0, "gamma": 1.3, "R": r.reshape(-1).tolist(), "t": [0.0, 0.0, 1.3]}]}
    r_pred = r @ rotation_about(np.array([0.0, 0.0, 1.0]), np.radians(rotation_offset_deg))
    results = [{"image_id": 1, "category_id": 1, "bbox": [10, 10, 20, 20], "score": 0.9, "theta": theta_pred,
                "phi": 30.0, "gamma": 1.3, "R": r_pred.reshape(-1).tolist(), "t": [0.0, 0.0, 1.3]}]
    return labels, results


def test_scores_keep_both_errors_when_a_symmetry_is_declared():
    labels, results = _one_object(10.0, 190.0, rotation_offset_deg=180.0)
    plain = score(labels, results)
    assert not set(SYMMETRY_METRIC_NAMES) & set(plain)   # nothing new without a declared symmetry
    sym = score(labels, results, symmetry=2)
    assert sym["theta_median_deg"] == pytest.approx(180.0) and sym["theta_sym_median_deg"] == pytest.approx(0.0)
    points = np.random.default_rng(0).normal(size=(50, 3)) * [0.2, 0.1, 0.05]
    pose = pose_metrics(labels, results, points, 0.5, symmetric=True, symmetry=2)
    assert pose["rot_err_median_deg"] == pytest.approx(180.0) and pose["rot_sym_err_median_deg"] == pytest.approx(0.0)
    assert "rot_sym_err_median_deg" not in pose_metrics(labels, results, points, 0.5)


def test_tables_show_the_symmetric_errors_only_when_declared():
    from drwlc.evaluation.tables import tables_markdown

    labels, results = _one_object(10.0, 190.0)
    assert "symmetry" not in tables_markdown({"check": {"clean": score(labels, results)}})
    table = tables_markdown({"check": {"clean": score(labels, results, symmetry=2)}})
    assert "Modulo the object's symmetry" in table and "| check | clean | 180.000 | 180.000 | 0.000 | 0.000 |" in table


def test_learn_refers_its_pose_code_to_the_labels_distance():
    from drwlc.detr.config import LearnConfig
    from drwlc.detr.model import DETRDR
    from drwlc.detr.train import with_gamma_ref

    labels = {"annotations": [{"gamma": 0.32}, {"gamma": 0.32}, {"gamma": 0.35}]}
    assert with_gamma_ref(LearnConfig(), labels).model.gamma_ref == pytest.approx(0.32)
    fixed = from_params(LearnConfig, {"model": {"gamma_ref": 2.0}}, "learn")
    assert with_gamma_ref(fixed, labels).model.gamma_ref == 2.0
    with pytest.raises(InputError, match="learn.model.gamma_ref is null and the training labels carry no gamma"):
        with_gamma_ref(LearnConfig(), {"annotations": [{}]})
    with pytest.raises(InputError, match="gamma_ref is null"):
        DETRDR(LearnConfig().model)
