"""The simulated capture rig, its camera effects, and the import of a real capture."""

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from drwlc.capture.config import DEFAULT_OBJECT, CaptureConfig
from drwlc.capture.folder import import_capture
from drwlc.capture.stage import run_capture
from drwlc.core.config import from_params
from drwlc.core.errors import InputError
from drwlc.core.io import read_mask, read_rgb, write_png
from drwlc.formats.transforms_json import read_transforms
from drwlc.geometry.viewpoint import viewpoint_to_c2w
from drwlc.sim.effects import CameraEffects
from drwlc.sim.simulator import Simulator

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def capture(tmp_path_factory):
    out = tmp_path_factory.mktemp("capture")
    cfg = from_params(CaptureConfig, {"size": 48, "heldout_views": 4, "seed": 3}, "capture")
    run_capture(cfg, out / "rig", out / "rig_gt", out / "heldout", out / "sheet.png")
    return out


def test_capture_writes_52_posed_views_and_ground_truth(capture):
    tr = read_transforms(capture / "rig" / "transforms.json")
    assert len(tr.frames) == 52 and tr.fov_deg == pytest.approx(40.0)
    assert read_rgb(capture / "rig" / tr.frames[0].file_path).shape == (48, 48, 3)
    gt = json.loads((capture / "rig_gt" / "boxes.json").read_text())
    assert len(gt["images"]) == 52 and len(gt["annotations"]) == 52
    ann = gt["annotations"][20]
    theta, phi, gamma = tr.frames[20].viewpoint
    assert (ann["theta"], ann["phi"], ann["gamma"]) == pytest.approx((theta, phi, gamma))
    mask = read_mask(capture / "rig_gt" / "masks" / "020.png")
    ys, xs = np.nonzero(mask)
    assert ann["bbox"] == [xs.min(), ys.min(), xs.max() + 1 - xs.min(), ys.max() + 1 - ys.min()]
    assert (capture / "sheet.png").stat().st_size > 1000
    assert len(read_transforms(capture / "heldout" / "transforms.json").frames) == 4


def test_training_folder_holds_no_ground_truth(capture):
    names = {p.name for p in (capture / "rig").rglob("*")}
    assert not any("mask" in n or "box" in n for n in names)


def test_capture_looks_real_not_clean(capture):
    tr = read_transforms(capture / "rig" / "transforms.json")
    with Simulator(DEFAULT_OBJECT) as sim:
        clean = sim.render(tr.frames[5].c2w, 48, 40.0)
    real = read_rgb(capture / "rig" / tr.frames[5].file_path).astype(float)
    backdrop = ~clean["mask"]
    diff = real - clean["rgb"]
    # Noise and blur leave the backdrop near white but not constant, and the object close.
    assert real[backdrop].mean() > 225
    assert diff[backdrop].std() > 1.0
    assert np.abs(diff).mean() < 20


def test_camera_effects_differ_per_camera_and_are_seeded():
    img = np.full((16, 16, 3), 128, np.uint8)
    fx = CameraEffects(exposure_jitter=0.1, white_balance_jitter=0.1, noise_std=0.0, blur_sigma=0.0)
    a = fx.apply(img, np.random.default_rng(1))
    b = fx.apply(img, np.random.default_rng(2))
    assert not np.array_equal(a, b)
    assert np.array_equal(a, fx.apply(img, np.random.default_rng(1)))
    # Without noise a flat image stays flat within each channel: a gain, not a pattern.
    assert all(np.unique(a[..., c]).size == 1 for c in range(3))


@pytest.mark.parametrize("params, message", [
    ({"size": 8}, "capture.size"),
    ({"size": 64.5}, "capture.size"),
    ({"fov_deg": 179.0}, "capture.fov_deg"),
    ({"fov_deg": 0}, "capture.fov_deg"),
    ({"radius": -1.0}, "capture.radius"),
    ({"source": "camera"}, "capture.source"),
    ({"sise": 64}, "capture.sise is not a known parameter"),
    ({"effects": {"noise_std": 2.0}}, "capture.effects.noise_std"),
])
def test_bad_capture_parameters_are_named(params, message):
    with pytest.raises(InputError, match=message):
        from_params(CaptureConfig, params, "capture")


def _real_capture(folder: Path, n=3, sizes=None):
    frames = []
    for i in range(n):
        size = (sizes or [32] * n)[i]
        write_png(folder / f"img_{i}.png", np.full((size, size, 3), 200, np.uint8))
        frames.append({"file_path": f"img_{i}.png",
                       "transform_matrix": viewpoint_to_c2w(40.0 * i, 20.0, 2.0).tolist()})
    (folder / "transforms.json").write_text(json.dumps({"camera_angle_x": 0.8, "frames": frames}))


def test_import_real_capture(tmp_path):
    _real_capture(tmp_path / "in")
    tr = import_capture(tmp_path / "in", tmp_path / "rig")
    assert len(tr.frames) == 3
    back = read_transforms(tmp_path / "rig" / "transforms.json")
    assert np.allclose(back.c2w(), tr.c2w())
    # Oriented and scaled (capture.scale: null): the median camera distance becomes the rig radius;
    # with capture.orient: given the capture keeps its own units.
    assert json.loads((tmp_path / "rig" / "transforms.json").read_text())["rig_radius"] == pytest.approx(1.3)
    import_capture(tmp_path / "in", tmp_path / "rig", orient="given")
    assert json.loads((tmp_path / "rig" / "transforms.json").read_text())["rig_radius"] == pytest.approx(2.0)


def test_import_resamples_mixed_sizes_into_the_rig_camera(tmp_path):
    _real_capture(tmp_path / "in", sizes=[32, 32, 40])
    import_capture(tmp_path / "in", tmp_path / "rig", size=24, fov_deg=40.0)
    assert {read_rgb(p).shape for p in (tmp_path / "rig" / "images").glob("*.png")} == {(24, 24, 3)}


def test_import_rejects_corrupt_and_missing_images_without_output(tmp_path):
    _real_capture(tmp_path / "in2")
    (tmp_path / "in2" / "img_1.png").write_bytes(b"not a png")
    with pytest.raises(InputError, match="img_1.png: not a readable image"):
        import_capture(tmp_path / "in2", tmp_path / "rig")
    (tmp_path / "in2" / "img_1.png").unlink()
    with pytest.raises(InputError, match="img_1.png not found"):
        import_capture(tmp_path / "in2", tmp_path / "rig")
    assert not (tmp_path / "rig").exists()


def test_capture_stage_bad_param_one_line_exit_2_and_keeps_outputs(tmp_path):
    (tmp_path / "stages").mkdir()
    (tmp_path / "stages" / "capture.py").write_text((ROOT / "stages" / "capture.py").read_text())
    (tmp_path / "params.yaml").write_text("capture:\n  size: 4\n")
    (tmp_path / "data" / "rig").mkdir(parents=True)
    (tmp_path / "data" / "rig" / "keep.txt").write_text("earlier output")
    proc = subprocess.run([sys.executable, "stages/capture.py", "--rig", "data/rig", "--rig-gt", "data/rig_gt",
                           "--heldout", "data/heldout", "--sheet", "sheet.png", "--sfm", "data/sfm",
                           "--report", "reports"],
                          cwd=tmp_path, capture_output=True, text=True)
    assert proc.returncode == 2
    lines = [ln for ln in proc.stderr.splitlines() if "pybullet build time" not in ln]
    assert lines == ["params.yaml: capture.size=4 must be an integer in [16, 2048]"]
    assert (tmp_path / "data" / "rig" / "keep.txt").read_text() == "earlier output"
