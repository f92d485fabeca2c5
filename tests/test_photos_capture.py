"""Photos in (capture.source: photos) and every folder capture oriented, centred and scaled.

Orientation: a capture in any world (rotated, moved, scaled) is put in the rig frame from its
cameras alone, so a capture rotated and scaled at random imports to the same rig as the upright
one. Structure from motion: the refusals (too few photos, photos of two sizes, two
disconnected groups, nothing that matches) are one line naming the folder, and nothing is
written; the capture stage run as dvc runs it exits 2 with that one line on the bad inputs that
need no structure from motion. The whole photos path through `dvc repro` is
tests/test_folder_capture_pipeline.py's.
"""

from __future__ import annotations

import json
import re
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from drwlc.capture.config import CaptureConfig
from drwlc.capture.demo import make_demo_capture, make_person_capture
from drwlc.capture.folder import import_capture
from drwlc.capture.orient import orientation, rotation_to_z
from drwlc.capture.stage import run_capture
from drwlc.core.config import from_params
from drwlc.core.errors import InputError
from drwlc.core.io import write_png
from drwlc.formats.transforms_json import rig_geometry
from drwlc.geometry.pose6d import so3_exp
from drwlc.geometry.viewpoint import c2w_to_viewpoint, look_at_c2w
from drwlc.watch.strategies import watch_viewpoints

ROOT = Path(__file__).resolve().parents[1]


def _hand_held(n: int, rng, distance=(1.3, 1.3)) -> tuple[np.ndarray, np.ndarray]:
    """(c2w, viewpoints) of a person's cameras: two loops around the origin (a step of about 360 / (n / 2)
    degrees of azimuth, elevations 25 and 50) at `distance` (a range), each rolled and aimed a little off."""
    step = 720.0 / n
    theta = (np.arange(n) // 2) * step + np.where(np.arange(n) % 2, step / 2, 0.0) + rng.uniform(-0.2, 0.2, n) * step
    views = np.stack([theta % 360, np.where(np.arange(n) % 2, 25.0, 50.0), rng.uniform(*distance, n)], 1)
    c2ws = []
    for theta, phi, gamma in views:
        t, p = np.radians(theta), np.radians(phi)
        eye = gamma * np.array([np.cos(p) * np.cos(t), np.cos(p) * np.sin(t), np.sin(p)])
        c2w = look_at_c2w(eye, rng.normal(0, 0.01, 3))
        roll = so3_exp(np.radians(rng.normal(0, 10)) * c2w[:3, 2])
        c2w[:3, :3] = roll @ c2w[:3, :3]
        c2ws.append(c2w)
    return np.stack(c2ws), views


def _moved(c2ws: np.ndarray, rotation: np.ndarray, scale: float, shift: np.ndarray) -> np.ndarray:
    out = c2ws.copy()
    out[:, :3, :3] = rotation @ c2ws[:, :3, :3]
    out[:, :3, 3] = scale * c2ws[:, :3, 3] @ rotation.T + shift
    return out


@pytest.mark.parametrize("distance, phi_tolerance", [((1.3, 1.3), 1.0), ((1.1, 1.5), 4.0)])
def test_orientation_recovers_the_viewpoints_of_a_capture_in_any_world(distance, phi_tolerance):
    rng = np.random.default_rng(4)
    c2ws, views = _hand_held(40, rng, distance)
    moved = _moved(c2ws, so3_exp(rng.normal(size=3)), 3.7, rng.normal(size=3) * 5)
    similarity, report = orientation(moved, radius=1.3)
    theta, phi, gamma = c2w_to_viewpoint(similarity.c2w(moved))
    # Up from the cameras' plane, whatever their roll: exact to a fraction of a degree when each loop
    # keeps its height, tilted by a few when the distance wanders (the camera heights with it);
    # theta 0 is the first camera; the median distance is the rig radius.
    assert report["up_from"] == "camera plane"
    assert np.abs(phi - views[:, 1]).max() < phi_tolerance
    d_theta = (theta - (views[:, 0] - views[0, 0])) % 360
    assert np.minimum(d_theta, 360 - d_theta).max() < 1.5 * phi_tolerance
    assert np.median(gamma) == pytest.approx(1.3, rel=1e-6)
    assert gamma / gamma.mean() == pytest.approx(views[:, 2] / views[:, 2].mean(), rel=0.02)
    # A metric scale keeps the units: 3.7 capture units a metre of the truth, given as metres a unit.
    _, metric = orientation(moved, scale=1 / 3.7)
    assert metric["median_distance"] == pytest.approx(np.median(views[:, 2]), rel=0.02)


def test_cameras_on_a_line_are_refused_in_one_line_and_nothing_is_written(tmp_path):
    make_demo_capture(tmp_path / "in", count=12, width=48, height=36)
    doc = json.loads((tmp_path / "in" / "transforms.json").read_text())
    for frame, x in zip(doc["frames"], np.linspace(-1, 1, 12)):  # walked past the object, not around it
        frame["transform_matrix"] = look_at_c2w([x, -2.0, 0.5], [0.0, 0.0, 0.0]).tolist()
    (tmp_path / "in" / "transforms.json").write_text(json.dumps(doc))
    with pytest.raises(InputError, match=r"in/transforms.json: the cameras all lie on one line .* walk around"):
        import_capture(tmp_path / "in", tmp_path / "rig", 32, 40.0)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["in"]


def test_rotation_to_z_takes_up_to_z():
    for up in (np.array([0.0, 0.0, 1.0]), np.array([0.0, 0.0, -1.0]), np.array([0.3, -0.5, 0.81])):
        up = up / np.linalg.norm(up)
        r = rotation_to_z(up)
        assert np.allclose(r @ up, [0, 0, 1]) and np.allclose(r @ r.T, np.eye(3)) and np.linalg.det(r) > 0


@pytest.mark.parametrize("scale", [0, -2.0, True, "big"])
def test_capture_scale_must_be_positive(scale):
    with pytest.raises(InputError, match=r"params.yaml: capture.scale=.* must be a positive number"):
        from_params(CaptureConfig, {"source": "folder", "scale": scale}, "capture")


def test_a_capture_rotated_and_scaled_at_random_imports_to_the_same_rig(tmp_path):
    make_demo_capture(tmp_path / "up", count=20, width=64, height=48, seed=2)
    shutil.copytree(tmp_path / "up", tmp_path / "moved")
    doc = json.loads((tmp_path / "moved" / "transforms.json").read_text())
    rng = np.random.default_rng(9)
    c2ws = _moved(np.array([f["transform_matrix"] for f in doc["frames"]]), so3_exp(rng.normal(size=3)), 3.7,
                  rng.normal(size=3))
    for frame, c2w in zip(doc["frames"], c2ws):
        frame["transform_matrix"] = c2w.tolist()
    (tmp_path / "moved" / "transforms.json").write_text(json.dumps(doc))
    rigs = {}
    for name in ("up", "moved"):
        import_capture(tmp_path / name, tmp_path / f"rig_{name}", 32, 40.0, tmp_path / f"held_{name}", 0.15)
        rigs[name] = json.loads((tmp_path / f"rig_{name}" / "transforms.json").read_text())
    # The same frames, held out the same way, at the same poses to the written digit, the same
    # images: nerf_fit, watch and label_boxes are deterministic functions of these bytes
    # (tests/test_pipeline.py's forced re-runs), so they give the same views and labels.
    assert rigs["up"]["frames"] == rigs["moved"]["frames"]
    assert rigs["up"]["heldout_frames"] == rigs["moved"]["heldout_frames"]
    assert rigs["moved"]["orientation"]["scale"] == pytest.approx(rigs["up"]["orientation"]["scale"] / 3.7)
    for image in sorted((tmp_path / "rig_up" / "images").glob("*.png")):
        assert image.read_bytes() == (tmp_path / "rig_moved" / "images" / image.name).read_bytes()
    views = [watch_viewpoints("loop", 30, 30, rig_geometry(tmp_path / f"rig_{n}" / "transforms.json")[0])
             for n in ("up", "moved")]
    assert np.array_equal(views[0], views[1])


def _photos(folder: Path, count: int, seed: int = 0, size=(200, 150), **kw) -> None:
    make_person_capture(folder, count=count, width=size[0], height=size[1], seed=seed, **kw)


def _stage(tmp_path: Path, folder: Path, **params):
    cfg = from_params(CaptureConfig, {"source": "photos", "folder": str(folder), **params}, "capture")
    (tmp_path / "rig").mkdir(exist_ok=True)
    (tmp_path / "rig" / "keep.txt").write_text("earlier output")
    run_capture(cfg, tmp_path / "rig", tmp_path / "rig_gt", tmp_path / "heldout", tmp_path / "sheet.png",
                sfm=tmp_path / "sfm", report=tmp_path / "reports", progress=False)


def _nothing_written(tmp_path: Path) -> None:
    assert [p.name for p in (tmp_path / "rig").iterdir()] == ["keep.txt"]
    for name in ("sfm", "rig_gt", "heldout", "reports", "sheet.png"):
        assert not (tmp_path / name).exists(), name
    assert not [p for p in tmp_path.iterdir() if p.name.endswith(".tmp")]


def test_five_photos_are_refused_before_any_work(tmp_path):
    _photos(tmp_path / "in", 5, size=(64, 48))
    with pytest.raises(InputError, match=r"in/images: 5 photos; structure from motion needs at least 20 .* take 40 "
                                         r"to 80 photos"):
        _stage(tmp_path, tmp_path / "in")
    _nothing_written(tmp_path)


def test_photos_of_two_sizes_are_refused(tmp_path):
    _photos(tmp_path / "in", 22, size=(64, 48))
    write_png(tmp_path / "in" / "images" / "IMG_0003.png", np.zeros((60, 80, 3), np.uint8))
    with pytest.raises(InputError, match=r"in/images: photos of 2 sizes \(64x48: 21 \(e.g. IMG_0000.png\), "
                                         r"80x60: 1 \(e.g. IMG_0003.png\)\).* one camera at one size"):
        _stage(tmp_path, tmp_path / "in")
    _nothing_written(tmp_path)


def test_photos_that_match_nothing_are_refused(tmp_path):
    rng = np.random.default_rng(0)
    for i in range(20):  # noise: features, but none two photos share
        write_png(tmp_path / "in" / f"n{i:02d}.png", rng.integers(0, 255, (48, 64, 3), dtype=np.uint8))
    with pytest.raises(InputError, match=r"in: (no two photos could be matched|\d+ of 20 photos registered).* "
                                         r"texture"):
        _stage(tmp_path, tmp_path / "in")
    _nothing_written(tmp_path)


def test_two_disconnected_groups_of_photos_are_refused(tmp_path):
    # Two tables in two rooms: each group registers on its own, nothing links them.
    _photos(tmp_path / "a", 16, seed=1, loops=((35.0, 1.0),))
    _photos(tmp_path / "b", 16, seed=2, loops=((35.0, 1.0),))
    (tmp_path / "in").mkdir()
    for group in ("a", "b"):
        for p in (tmp_path / group / "images").glob("*.png"):
            shutil.copyfile(p, tmp_path / "in" / f"{group}_{p.name}")
    with pytest.raises(InputError, match=r"in: the photos register in 2 disconnected groups \(\d+ and \d+ photos, "
                                         r"e.g. [ab]_IMG_\d+.png, [ab]_IMG_\d+.png\).* overlaps its neighbours"):
        _stage(tmp_path, tmp_path / "in", sfm={"min_registered": 10})
    _nothing_written(tmp_path)


def _five_photos(folder: Path) -> dict:
    _photos(folder, 5, size=(64, 48))
    return {"source": "photos"}


def _two_sizes(folder: Path) -> dict:
    _photos(folder, 22, size=(64, 48))
    write_png(folder / "images" / "IMG_0003.png", np.zeros((60, 80, 3), np.uint8))
    return {"source": "photos"}


def _scale_not_positive(folder: Path) -> dict:
    make_demo_capture(folder, count=12, width=48, height=36)
    return {"source": "folder", "scale": -1.5}


def _cameras_on_a_line(folder: Path) -> dict:
    make_demo_capture(folder, count=12, width=48, height=36)
    doc = json.loads((folder / "transforms.json").read_text())
    for frame, x in zip(doc["frames"], np.linspace(-1, 1, 12)):
        frame["transform_matrix"] = look_at_c2w([x, -2.0, 0.5], [0.0, 0.0, 0.0]).tolist()
    (folder / "transforms.json").write_text(json.dumps(doc))
    return {"source": "folder", "heldout_share": 0}  # 12 frames: none to hold out


@pytest.mark.parametrize("make, message", [
    (_five_photos, r"^in/images: 5 photos; structure from motion needs at least 20 .* take 40 to 80 photos"),
    (_two_sizes, r"^in/images: photos of 2 sizes .* one camera at one size"),
    (_scale_not_positive, r"^params.yaml: capture.scale=-1.5 must be a positive number"),
    (_cameras_on_a_line, r"^in/transforms.json: the cameras all lie on one line .* walk around the object"),
], ids=["five photos", "two sizes", "scale not positive", "cameras on one line"])
def test_the_capture_stage_refuses_bad_input_in_one_line_exit_2_nothing_written(tmp_path, make, message):
    # The stage as dvc runs it: the message is one line on stderr naming the file, the exit status 2,
    # and no output (the rig folder keeps what an earlier run wrote). Two disconnected groups and
    # photos that match nothing take structure from motion: their InputError is tested above.
    params = make(tmp_path / "in")
    doc = {"capture": {"folder": "in", "size": 32, **params}}
    (tmp_path / "params.yaml").write_text(json.dumps(doc))  # JSON is YAML
    (tmp_path / "rig").mkdir()
    (tmp_path / "rig" / "keep.txt").write_text("earlier output")
    proc = subprocess.run([sys.executable, str(ROOT / "stages" / "capture.py"), "--rig", "rig", "--rig-gt", "rig_gt",
                           "--heldout", "heldout", "--sheet", "sheet.png", "--sfm", "sfm", "--report", "reports",
                           "--no-progress"], cwd=tmp_path, capture_output=True, text=True)
    lines = [ln for ln in proc.stderr.splitlines() if "pybullet build time" not in ln]
    assert proc.returncode == 2, proc.stderr
    assert len(lines) == 1 and re.search(message, lines[0]), proc.stderr
    _nothing_written(tmp_path)
