"""`drwlc detect` on a folder: COCO results in original pixels, overlays, one corrupt file skipped."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest
from detr_toys import write_learn_checkpoint
from doc_blocks import section_block

from drwlc.cli import parser as cli
from drwlc.core.errors import InputError
from drwlc.core.io import write_png
from drwlc.geometry.detection_pose import gamma_scale
from drwlc.geometry.intrinsics import Intrinsics

TINY_MODEL = {"input_size": 32, "channels": [8, 8, 16, 16], "d_model": 16, "nhead": 2, "ffn_dim": 32,
              "num_queries": 3, "enc_layers": 1, "dec_layers": 1, "gamma_ref": 1.3}


@pytest.fixture(scope="module")
def model_path(tmp_path_factory):
    path = tmp_path_factory.mktemp("model") / "model.pt"
    write_learn_checkpoint(path, TINY_MODEL, step=1, categories=[{"id": 7, "name": "racecar"}])
    return path


@pytest.fixture()
def folder(tmp_path):
    d = tmp_path / "images"
    rng = np.random.default_rng(0)
    write_png(d / "a_wide.png", rng.integers(0, 255, (40, 90, 3), dtype=np.uint8))
    write_png(d / "b_tall.png", rng.integers(0, 255, (70, 30, 3), dtype=np.uint8))
    (d / "c_corrupt.png").write_bytes(b"\x89PNG not really")
    return d


def test_folder_with_a_corrupt_file(model_path, folder, tmp_path, capsys):
    out = tmp_path / "pred.json"
    status = cli.main(["detect", str(folder), "--model", str(model_path), "--out", str(out),
                       "--score-threshold", "0", "--top-k", "2", "--overlay", str(tmp_path / "overlay")])
    assert status == 1
    err = capsys.readouterr().err
    assert "c_corrupt.png" in err and err.count("warning:") == 1 and "error:" not in err
    results = json.loads(out.read_text())
    files = {r["file_name"].rsplit("/", 1)[-1] for r in results}
    assert files == {"a_wide.png", "b_tall.png"}
    sizes = {"a_wide.png": (90, 40), "b_tall.png": (30, 70)}
    for r in results:
        w, h = sizes[r["file_name"].rsplit("/", 1)[-1]]
        x, y, bw, bh = r["bbox"]
        assert 0 <= x and x + bw <= w + 1e-6 and 0 <= y and y + bh <= h + 1e-6
        assert r["category_id"] == 7 and 0 <= r["theta"] < 360 and 0 <= r["phi"] <= 90 and r["gamma"] > 0
    assert sorted(p.name for p in (tmp_path / "overlay").iterdir()) == ["a_wide.png", "b_tall.png"]


def test_field_of_view_rescales_gamma(model_path):
    class M:
        fov_deg = 40.0
    assert gamma_scale(M(), Intrinsics.from_fov(128, 40.0)) == pytest.approx(1.0)
    # A narrower lens (longer focal) sees the object larger at the same distance: gamma grows.
    assert gamma_scale(M(), Intrinsics.from_fov(128, 20.0)) > 2.0
    assert gamma_scale(M(), None) == 1.0


def test_bad_input_is_one_line(model_path, tmp_path):
    proc = subprocess.run([sys.executable, "-m", "drwlc", "detect", str(tmp_path / "missing"),
                           "--model", str(model_path), "--out", str(tmp_path / "p.json")],
                          capture_output=True, text=True)
    assert proc.returncode == 2
    assert proc.stderr.strip().count("\n") == 0 and "no such file or folder" in proc.stderr
    assert not (tmp_path / "p.json").exists()


def _with_model_config(src, dst, **keys):
    """A copy of checkpoint `src` at `dst`, its model config with `keys` added."""
    import torch

    from drwlc.training.checkpoint import save_checkpoint

    state = torch.load(src, map_location="cpu", weights_only=True)
    save_checkpoint(dst, {**state, "model_config": {**state["model_config"], **keys}})
    return dst


# The keys of the removed bins pose head, as a regression's checkpoint written before the removal holds them.
OLD_REGRESS_KEYS = {"pose_head": "regress", "theta_bins": 36, "phi_bins": 9, "bin_sigma": 1.0,
                    "bin_logit_scale": 10.0, "bin_feature_grad": 0.3, "hypotheses": 5}


def test_a_regression_checkpoint_from_before_the_bins_removal_detects_the_same(model_path, folder, tmp_path):
    old = _with_model_config(model_path, tmp_path / "old.pt", **OLD_REGRESS_KEYS)
    outs = []
    for path in (model_path, old):
        out = tmp_path / f"{path.stem}.json"
        assert cli.main(["detect", str(folder), "--model", str(path), "--out", str(out), "--score-threshold", "0",
                         "--top-k", "2"]) == 1  # the corrupt file
        outs.append(json.loads(out.read_text()))
    assert outs[0] == outs[1] and outs[0]


def test_a_bins_head_checkpoint_is_one_line_exit_2(model_path, folder, tmp_path, capsys):
    bins = _with_model_config(model_path, tmp_path / "bins.pt", **{**OLD_REGRESS_KEYS, "pose_head": "bins"})
    out = tmp_path / "p.json"
    status = cli.main(["detect", str(folder), "--model", str(bins), "--out", str(out)])
    err = capsys.readouterr().err.strip()
    assert status == 2 and err.count("\n") == 0, err
    assert str(bins) in err and "removed bins pose head" in err and "retrain" in err
    assert not out.exists()


# ---- camera, 6-DoF pose, BOP results ---------------------------------------------------------

from drwlc.formats.bop import read_results_csv  # noqa: E402
from drwlc.formats.camera_file import read_camera  # noqa: E402
from drwlc.geometry.pose6d import Rt_to_pose, project  # noqa: E402
from drwlc.geometry.viewpoint import angle_error  # noqa: E402


@pytest.fixture()
def same_size(tmp_path):
    d = tmp_path / "same"
    rng = np.random.default_rng(1)
    for name in ("000003.png", "000004.png"):
        write_png(d / "000007" / "rgb" / name, rng.integers(0, 255, (48, 64, 3), dtype=np.uint8))
    return d / "000007" / "rgb"


def _camera(tmp_path, **changes):
    doc = {"fx": 70.0, "fy": 72.0, "cx": 30.5, "cy": 24.0, "width": 64, "height": 48, **changes}
    (tmp_path / "camera.json").write_text(json.dumps(doc))
    return tmp_path / "camera.json"


def test_camera_gives_every_detection_R_t_and_a_bop_csv(model_path, same_size, tmp_path):
    out, csv = tmp_path / "pred.json", tmp_path / "res.csv"
    cam = _camera(tmp_path)
    status = cli.main(["detect", str(same_size), "--model", str(model_path), "--out", str(out), "--camera", str(cam),
                       "--score-threshold", "0", "--top-k", "2", "--bop", str(csv), "--obj-id", "4"])
    assert status == 0
    results = json.loads(out.read_text())
    intr = read_camera(cam)
    assert 2 <= len(results) <= 4  # at most 2 an image: overlapping ones are merged (drwlc.detr.multiscale)
    for r in results:
        rot, t = np.reshape(r["R"], (3, 3)), np.asarray(r["t"])
        x, y, w, h = r["bbox"]
        assert np.allclose(project(t, intr), [x + w / 2, y + h / 2])  # the box centre
        p = Rt_to_pose(rot, t, intr)
        assert angle_error(float(p["theta"]), r["theta"]) < 1e-6 and float(p["gamma"]) == pytest.approx(r["gamma"])
    rows = read_results_csv(csv)
    # Ids from the BOP layout of the paths; one time for all lines of an image; t in millimetres.
    assert sorted({(b["scene_id"], b["im_id"], b["obj_id"]) for b in rows}) == [(7, 3, 4), (7, 4, 4)]
    by_image = {}
    for b in rows:
        by_image.setdefault(b["im_id"], set()).add(b["time"])
    assert all(len(times) == 1 and next(iter(times)) > 0 for times in by_image.values())
    for b, r in zip(rows, results):
        assert np.allclose(b["R"], np.reshape(r["R"], (3, 3))) and np.allclose(b["t"], np.asarray(r["t"]) * 1000)
        assert b["score"] == pytest.approx(r["score"])


@pytest.mark.parametrize("extra, message", [
    (["--bop", "res.csv"], "--bop needs --obj-id"),
    (["--camera", "CAM", "--fov-deg", "40"], "use one"),
    (["--camera", "BADCAM"], "lacks fy"),
    (["--camera", "SMALLCAM"], "intrinsics are for a 32x48 image, the image is 64x48"),
    (["--camera", "OUTSIDE"], "outside the 64x48 image"),
    (["--camera", "FISHEYE"], "camera_model OPENCV_FISHEYE is not supported"),
])
def test_bad_camera_or_bop_options_exit_2_and_write_nothing(model_path, same_size, tmp_path, capsys, extra, message):
    cams = {"CAM": _camera(tmp_path)}
    for key, changes in (("BADCAM", {"fy": None}), ("SMALLCAM", {"width": 32, "cx": 15.5}), ("OUTSIDE", {"cx": 80.0}),
                         ("FISHEYE", {"camera_model": "OPENCV_FISHEYE", "k1": 0.1})):
        doc = {"fx": 70.0, "fy": 72.0, "cx": 30.5, "cy": 24.0, "width": 64, "height": 48, **changes}
        doc = {k: v for k, v in doc.items() if v is not None}
        (tmp_path / f"{key}.json").write_text(json.dumps(doc))
        cams[key] = tmp_path / f"{key}.json"
    extra = [str(cams.get(a, a)) if a in cams else (str(tmp_path / a) if a.endswith(".csv") else a) for a in extra]
    out = tmp_path / "pred.json"
    status = cli.main(["detect", str(same_size), "--model", str(model_path), "--out", str(out),
                       "--overlay", str(tmp_path / "overlay"), *extra])
    err = capsys.readouterr().err.strip()
    assert status == 2 and message in err and err.count("\n") == 0, err  # a progress bar is wiped (\r)
    assert err.split("\r")[-1].startswith("error: ")
    assert not out.exists() and not (tmp_path / "res.csv").exists()
    assert not (tmp_path / "overlay").exists() or not any((tmp_path / "overlay").iterdir())


def test_missing_camera_key_from_the_command_line_is_one_line(model_path, same_size, tmp_path):
    cam = tmp_path / "cam.json"
    cam.write_text(json.dumps({"fl_x": 70.0, "cx": 32.0, "cy": 24.0, "w": 64, "h": 48}))
    proc = subprocess.run([sys.executable, "-m", "drwlc", "detect", str(same_size), "--model", str(model_path),
                           "--camera", str(cam), "--out", str(tmp_path / "p.json")], capture_output=True, text=True)
    assert proc.returncode == 2
    assert proc.stderr.strip().count("\n") == 0 and "lacks fl_y" in proc.stderr and str(cam) in proc.stderr
    assert not (tmp_path / "p.json").exists()


def test_the_readme_python_example_runs_as_written(tmp_path, monkeypatch, capsys):
    """The README's example on a toy project: a detector confident enough to answer, test_refine's
    block as the NerfTree, and the block's render at a known pose as the scenes image."""
    from test_refine import TRUTH, picture
    from test_refine_benchmark import toy_nerf

    from drwlc.geometry.pose6d import project
    from drwlc.geometry.viewpoint import angle_error

    model = {**TINY_MODEL, "input_size": 64}
    write_learn_checkpoint(tmp_path / "data/check/model.pt", model, step=1, confident=True,
                           meta={"fov_deg": 40.0, "render_size": 64})  # the toy picture's camera
    image, _ = picture(toy_nerf(tmp_path / "data" / "nerf"))
    write_png(tmp_path / "data/test/scenes/images/00000.png", image)
    monkeypatch.chdir(tmp_path)
    namespace = {}
    exec(compile(section_block("README.md", "From Python"), "README.md", "exec"), namespace)
    printed = capsys.readouterr().out
    assert printed.startswith("box ") and "theta" in printed
    det, R, t = namespace["det"], namespace["R"], namespace["t"]
    assert det.score > 0.5 and np.allclose(R @ R.T, np.eye(3), atol=1e-9)
    x, y, w, h = namespace["x"], namespace["y"], namespace["w"], namespace["h"]
    assert np.allclose(project(t, Intrinsics.from_fov(64, 40.0)), [x + w / 2, y + h / 2])  # the box's centre
    best = namespace["best"]  # refined from an untrained detector's pose to the toy's true one
    theta, phi, gamma = best.viewpoint
    assert best.refined and angle_error(theta, TRUTH["theta"]) < 2.0 and abs(phi - TRUTH["phi"]) < 2.0
    assert gamma == pytest.approx(TRUTH["gamma"], rel=0.03)


def test_the_detector_gives_boxes_viewpoints_and_poses_in_the_images_camera(model_path, tmp_path):
    from drwlc import Detector
    from drwlc.geometry.pose6d import project

    image = np.random.default_rng(2).integers(0, 255, (48, 64, 3), dtype=np.uint8)
    found = Detector(model_path, fov_deg=50.0, score_threshold=0.0, top_k=2).detect(image)
    assert 1 <= len(found) <= 2 and all(a.score >= b.score for a, b in zip(found, found[1:]))
    intr = Intrinsics.from_fov((64, 48), 50.0)
    for det in found:
        x, y, w, h = det.box
        assert det.R.shape == (3, 3) and np.allclose(det.R @ det.R.T, np.eye(3), atol=1e-9)
        assert np.allclose(project(det.t, intr), [x + w / 2, y + h / 2])  # the object's centre: the box's
        assert det.viewpoint == (det.theta, det.phi, det.gamma) and det.result["bbox"] == det.box
    with pytest.raises(InputError, match="camera and fov_deg both give the camera"):
        Detector(model_path, fov_deg=50.0, camera=intr)
    with pytest.raises(InputError, match="model checkpoint not found"):
        Detector(tmp_path / "missing.pt")


def test_a_camera_with_distortion_is_undistorted_before_detection(model_path, same_size, tmp_path):
    from drwlc import Detector
    from drwlc.core.io import read_rgb
    from drwlc.formats.camera_file import read_frame_camera
    from drwlc.geometry.intrinsics import remap_to_camera

    cam = _camera(tmp_path, k1=0.35, k2=0.1, p1=0.002)
    lens = read_frame_camera(cam)
    image = read_rgb(sorted(same_size.iterdir())[0])
    detector = Detector(model_path, camera=cam, score_threshold=0.0, top_k=2)
    seen = detector.undistort(image)
    # The capture importer's resampling into the pinhole camera of the same fx, fy, cx, cy.
    want = remap_to_camera(image.astype(np.float32), lens, lens.intrinsics, border=255.0)
    assert np.array_equal(seen, np.clip(np.round(want), 0, 255).astype(np.uint8))
    assert (seen[0, 0] == 255).all() and not np.array_equal(seen, image)  # past a pincushion lens's view: white
    pinhole = Detector(model_path, camera=lens.intrinsics, score_threshold=0.0, top_k=2)
    found = detector.detect(image)
    assert [d.result for d in found] == [{**r, "undistorted": True} for r in pinhole.results(seen)]
    raw = pinhole.detect(image)  # the distortion is not ignored: the raw image gives other answers
    assert any(not np.allclose(a.box, b.box) or a.theta != b.theta for a, b in zip(found, raw))

    out = tmp_path / "pred.json"
    assert cli.main(["detect", str(same_size), "--model", str(model_path), "--out", str(out), "--camera", str(cam),
                     "--score-threshold", "0", "--overlay", str(tmp_path / "overlay")]) == 0
    results = json.loads(out.read_text())
    assert len(results) == 2 and all(r["undistorted"] for r in results)
    assert results[0]["bbox"] == found[0].box


@pytest.mark.parametrize("case, message", [
    ("tiny", "image is 1x1 px, too small to search"),
    ("huge", "20000x20000"),
    ("empty_file", "not a readable image"),
    ("empty_folder", "has no images"),
])
def test_an_image_detection_cannot_search_is_one_line_exit_2_nothing_written(model_path, tmp_path, capsys, case,
                                                                              message):
    import struct
    import zlib

    target = tmp_path / "in"
    target.mkdir()
    if case == "tiny":
        write_png(target / "a.png", np.zeros((1, 1, 3), np.uint8))
    elif case == "huge":  # a PNG header of 20000 x 20000 px: refused before anything is decoded
        def chunk(kind, data):
            return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(kind + data))
        header = struct.pack(">IIBBBBB", 20000, 20000, 8, 2, 0, 0, 0)
        png = b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", header) + chunk(b"IDAT", zlib.compress(b"\0"))
        (target / "a.png").write_bytes(png + chunk(b"IEND", b""))
    elif case == "empty_file":
        (target / "a.png").write_bytes(b"")
    out = tmp_path / "pred.json"
    status = cli.main(["detect", str(target), "--model", str(model_path), "--out", str(out),
                       "--overlay", str(tmp_path / "overlay")])
    err = capsys.readouterr().err.strip()
    assert status == 2 and message in err and err.count("\n") == 0, err
    assert not out.exists() and not (tmp_path / "overlay").exists()


def test_detect_crop_pose_adds_each_detections_pnp_pose(model_path, tmp_path, monkeypatch):
    from drwlc.croppose.config import CropPoseConfig
    from drwlc.croppose.model import CoordNet
    from drwlc.croppose.pnp import CropPose, CropPoseEstimator, save_model

    crop_model = tmp_path / "crop.pt"
    cfg = CropPoseConfig(size=16, channels=[4, 8])
    save_model(crop_model, CoordNet(cfg.channels), np.zeros(3), np.ones(3), cfg)
    seen = []

    def pose(self, image, box, intr):  # an answer PnP could give, and what it was asked
        seen.append((image.shape, list(box), intr.width))
        return CropPose(np.eye(3), np.array([0.0, 0.0, 2.0]), 50, 60)

    monkeypatch.setattr(CropPoseEstimator, "pose", pose)
    image_dir = tmp_path / "images"
    write_png(image_dir / "a.png", np.random.default_rng(3).integers(0, 255, (48, 64, 3), dtype=np.uint8))
    out = tmp_path / "predictions.json"
    assert cli.main(["detect", str(image_dir), "--model", str(model_path), "--fov-deg", "50",
                     "--crop-pose", str(crop_model), "--score-threshold", "0", "--out", str(out)]) == 0
    results = json.loads(out.read_text())
    assert results and all(r["crop_R"] == np.eye(3).reshape(-1).tolist() and r["crop_t"] == [0.0, 0.0, 2.0]
                           and r["crop_inliers"] == 50 for r in results)
    assert [s[0] for s in seen] == [(48, 64, 3)] * len(results) and seen[0][2] == 64

def test_detect_with_a_crop_pose_file_of_another_kind_is_one_line_exit_2(model_path, tmp_path, capsys):
    out = tmp_path / "p.json"
    assert cli.main(["detect", str(tmp_path), "--model", str(model_path), "--crop-pose", str(model_path),
                     "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "not a crop pose model" in err and not out.exists()
