"""A real capture with masks (capture.source: folder): what nerfstudio and instant-ngp users have.

The capture is made from pybullet renders so the truth is known: RGBA (or RGB + masks/), not
square, a textured backdrop, an off-centre principal point and fx != fy. The import must put the
masked object on the white backdrop in the rig's camera exactly where the simulator draws it
there, and a very short nerf_fit must take it from there.
"""

from __future__ import annotations

import json
import re
import subprocess
import sys
from pathlib import Path

import cv2
import numpy as np
import pytest

from drwlc.capture.config import CaptureConfig
from drwlc.capture.folder import import_capture
from drwlc.capture.stage import run_capture
from drwlc.core.config import from_params
from drwlc.core.errors import InputError
from drwlc.core.io import read_rgb
from drwlc.formats.transforms_json import read_transforms
from drwlc.geometry.viewpoint import rig_viewpoints, viewpoint_to_c2w
from drwlc.sim.simulator import Simulator

ROOT = Path(__file__).resolve().parents[1]
OBJ = "racecar/racecar.urdf"
RADIUS, SRC_SIZE, SRC_FOV = 1.3, 128, 50.0
CROP_X, CROP_Y, CROP_W, CROP_H = 6, 30, 112, 84   # a non-square window off the render's centre
SQUASH = 0.75                                    # then rows resized by this: fy = 0.75 fx
RIG_SIZE = 48


def _backdrop(h: int, w: int, seed: int) -> np.ndarray:
    """A busy textured backdrop: coloured checks and noise, nowhere near white."""
    rng = np.random.default_rng(seed)
    yy, xx = np.mgrid[:h, :w]
    checks = ((yy // 9 + xx // 7) % 2)[..., None] * rng.uniform(40, 140, 3) + rng.uniform(20, 90, 3)
    return np.clip(checks + rng.normal(0, 12, (h, w, 3)), 0, 200).astype(np.uint8)


def _capture_images(views: np.ndarray):
    """(rgb, mask) of the capture camera for each viewpoint: crop, then squash the rows."""
    with Simulator(OBJ) as sim:
        rgbs, masks = sim.render_viewpoints(views, SRC_SIZE, SRC_FOV)
    out_h = int(round(CROP_H * SQUASH))
    for (theta, phi, _), rgb, mask in zip(views, rgbs, masks):
        window = (slice(CROP_Y, CROP_Y + CROP_H), slice(CROP_X, CROP_X + CROP_W))
        backdrop = _backdrop(CROP_H, CROP_W, int(theta * 10 + phi * 10000))  # one backdrop a viewpoint
        photo = np.where(mask[window][..., None], rgb[window], backdrop)
        m = mask[window].astype(np.uint8) * 255
        yield (cv2.resize(photo, (CROP_W, out_h), interpolation=cv2.INTER_AREA),
               cv2.resize(m, (CROP_W, out_h), interpolation=cv2.INTER_AREA))


def _intrinsics() -> dict:
    f = 0.5 * SRC_SIZE / np.tan(np.radians(SRC_FOV) / 2)
    cx, cy = SRC_SIZE / 2 - CROP_X, SRC_SIZE / 2 - CROP_Y     # NeRF convention: continuous pixel coordinates
    return {"fl_x": f, "fl_y": f * SQUASH, "cx": cx, "cy": cy * SQUASH, "w": CROP_W, "h": int(round(CROP_H * SQUASH))}


def make_capture(folder: Path, views: np.ndarray, masks: str = "alpha", per_frame: bool = False) -> None:
    """A nerfstudio-style folder: transforms.json (global or per-frame intrinsics) and images
    with the object's mask in their alpha channel ("alpha") or in masks/ ("masks")."""
    (folder / "images").mkdir(parents=True)
    frames = []
    for i, ((photo, mask), (theta, phi, gamma)) in enumerate(zip(_capture_images(views), views)):
        name = f"images/frame_{i:05d}.png"
        if masks == "alpha":
            cv2.imwrite(str(folder / name), np.dstack([photo[..., ::-1], mask]))
        else:
            cv2.imwrite(str(folder / name), photo[..., ::-1])
            (folder / "masks").mkdir(exist_ok=True)
            cv2.imwrite(str(folder / "masks" / f"frame_{i:05d}.png"), mask)
        frame = {"file_path": name, "transform_matrix": viewpoint_to_c2w(theta, phi, gamma).tolist()}
        frames.append({**frame, **_intrinsics()} if per_frame else frame)
    doc = {"camera_model": "OPENCV", "k1": 0.0, "k2": 0.0, "p1": 0.0, "p2": 0.0, "frames": frames}
    (folder / "transforms.json").write_text(json.dumps(doc if per_frame else {**_intrinsics(), **doc}))


@pytest.fixture(scope="module")
def capture(tmp_path_factory):
    root = tmp_path_factory.mktemp("real")
    make_capture(root / "in", rig_viewpoints(RADIUS))
    cfg = from_params(CaptureConfig, {"source": "folder", "folder": str(root / "in"), "size": RIG_SIZE,
                                      "heldout_share": 0.0}, "capture")
    run_capture(cfg, root / "rig", root / "rig_gt", root / "heldout", root / "sheet.png")
    return root


def test_import_puts_the_masked_object_on_white_where_the_rig_camera_sees_it(capture):
    tr = read_transforms(capture / "rig" / "transforms.json")
    assert len(tr.frames) == 52 and tr.fov_deg == pytest.approx(40.0)
    doc = json.loads((capture / "rig" / "transforms.json").read_text())
    assert doc["masks"] == "alpha" and doc["rig_radius"] == pytest.approx(RADIUS, rel=1e-6)
    assert np.allclose(doc["centre_offset"], 0.0, atol=1e-6)   # the cameras look at the origin already
    picks = [0, 9, 20, 37, 50]
    with Simulator(OBJ) as sim:
        truth = [sim.render(tr.frames[i].c2w, RIG_SIZE, 40.0) for i in picks]
    for i, t in zip(picks, truth):
        img = read_rgb(capture / "rig" / tr.frames[i].file_path).astype(float)
        assert img.shape == (RIG_SIZE, RIG_SIZE, 3)
        seen = np.abs(img - 255.0).max(-1) > 40                 # the object: away from the white backdrop
        iou = (seen & t["mask"]).sum() / (seen | t["mask"]).sum()
        assert iou > 0.8, (i, iou)
        assert img[~t["mask"]].mean() > 250                     # the textured backdrop is gone
        inner = cv2.erode(t["mask"].astype(np.uint8), np.ones((3, 3), np.uint8)).astype(bool)
        assert np.abs(img[inner] - t["rgb"][inner]).mean() < 25  # the object's own colours
    assert (capture / "rig_gt" / "NO_GROUND_TRUTH").is_file() and (capture / "sheet.png").is_file()


def test_masks_folder_and_per_frame_intrinsics_import_the_same(capture, tmp_path):
    views = rig_viewpoints(RADIUS)[[0, 9, 20, 37, 50]]
    make_capture(tmp_path / "in", views, masks="masks", per_frame=True)
    import_capture(tmp_path / "in", tmp_path / "rig", RIG_SIZE, 40.0)
    for i, src in enumerate([0, 9, 20, 37, 50]):
        a = read_rgb(tmp_path / "rig" / f"images/{i:03d}.png").astype(float)
        b = read_rgb(capture / "rig" / f"images/{src:03d}.png").astype(float)
        assert np.abs(a - b).max() <= 2


def test_a_short_nerf_fit_takes_the_imported_capture(capture, tmp_path):
    from drwlc.nerf.config import NerfFitConfig
    from drwlc.nerf.pipeline import run_nerf_fit

    cfg = from_params(NerfFitConfig, {"steps": 30, "batch_rays": 512, "grid_levels": [8, 16], "hidden": 16,
                                      "coarse_res": 16, "checkpoint_every": 10, "occupancy_interval": 5,
                                      "report_batch": 2, "figure_count": 1, "log_every": 10}, "nerf_fit")
    metrics = run_nerf_fit(cfg, capture / "rig", capture / "heldout", tmp_path / "nerf", tmp_path / "reports",
                           tmp_path / "resume", progress=False)
    assert "no held-out frames" in metrics["note"]
    # It learnt the images: well above a constant mid-grey guess at them (a fit that saw no rays would not).
    images = np.stack([read_rgb(p) for p in sorted((capture / "rig" / "images").glob("*.png"))]) / 255.0
    grey_psnr = -10 * np.log10(((images - 0.5) ** 2).mean())
    assert metrics["train_psnr"] > grey_psnr + 2, (metrics["train_psnr"], grey_psnr)
    meta = json.loads((tmp_path / "nerf" / "meta.json").read_text())
    assert meta["rig_radius"] == pytest.approx(RADIUS, rel=1e-6)
    # The silhouettes' visual hull (the scene box) holds the true object and not much more:
    # poses and intrinsics agree with the images.
    with Simulator(OBJ) as sim:
        half = sim.extent / 2
    lo, hi = np.asarray(meta["aabb"])
    assert np.all(lo < -0.9 * half) and np.all(hi > 0.9 * half), (lo, hi, half)
    assert np.all(lo > -half - 0.12) and np.all(hi < half + 0.12), (lo, hi, half)


def _frames_doc(folder: Path) -> dict:
    return json.loads((folder / "transforms.json").read_text())


@pytest.fixture()
def small(tmp_path):
    make_capture(tmp_path / "in", rig_viewpoints(RADIUS)[[0, 20, 40]], masks="masks")
    (tmp_path / "rig").mkdir()
    (tmp_path / "rig" / "keep.txt").write_text("earlier output")
    return tmp_path


def _edit(folder: Path, change) -> None:
    doc = _frames_doc(folder)
    change(doc)
    (folder / "transforms.json").write_text(json.dumps(doc))


@pytest.mark.parametrize("breakage, message", [
    (lambda f: (f / "transforms.json").unlink(), r"in/transforms.json: transforms.json not found"),
    (lambda f: (f / "images" / "frame_00001.png").unlink(), r"frames\[1\]: image .*frame_00001.png not found"),
    (lambda f: cv2.imwrite(str(f / "masks" / "frame_00002.png"), np.zeros((10, 12), np.uint8)),
     r"masks/frame_00002.png: mask is 12x10, its image images/frame_00002.png is 112x63"),
    (lambda f: _edit(f, lambda d: [d.pop(k) for k in ("fl_x", "fl_y", "cx", "cy", "w", "h")]),
     r"frames\[0\] \(images/frame_00000.png\): no intrinsics: needs fl_x"),
    (lambda f: _edit(f, lambda d: d.update(w=100, h=100)),
     r"frames\[0\] .*intrinsics are for a 100x100 image, the image is 112x63"),
    (lambda f: _edit(f, lambda d: d.update(camera_model="OPENCV_FISHEYE")),
     r"camera_model OPENCV_FISHEYE is not supported"),
    (lambda f: (f / "masks" / "frame_00001.png").unlink(),
     r"frames\[1\] .*mask from none, the frames before from masks"),
])
def test_bad_input_is_one_clear_line_and_no_output(small, breakage, message):
    breakage(small / "in")
    with pytest.raises(InputError, match=message):
        import_capture(small / "in", small / "rig", RIG_SIZE, 40.0)
    assert [p.name for p in (small / "rig").iterdir()] == ["keep.txt"]
    assert sorted(p.name for p in small.iterdir()) == ["in", "rig"]   # no temporary folder left behind


def test_an_object_cut_by_the_border_needs_a_narrower_view(small):
    # Frame 0's object now runs off the photo's top edge: a rig view wider than the photo would
    # have to guess what lies past it (white would be a lie), so it is refused with the widest fov that fits.
    path = small / "in" / "masks" / "frame_00000.png"
    mask = cv2.imread(str(path), cv2.IMREAD_GRAYSCALE)
    mask[0, 50:60] = 255
    cv2.imwrite(str(path), mask)
    with pytest.raises(InputError, match=r"frames\[0\] .*touches the image border "
                                         r".* lower capture.fov_deg to at most") as err:
        import_capture(small / "in", small / "rig", RIG_SIZE, 70.0)
    assert [p.name for p in (small / "rig").iterdir()] == ["keep.txt"]
    widest = float(re.search(r"at most ([0-9.]+)", str(err.value)).group(1))
    assert 5.0 < widest < 70.0
    import_capture(small / "in", small / "rig", RIG_SIZE, widest - 0.5)  # inside the photo: nothing to guess


def test_capture_stage_reports_bad_input_in_one_line(small):
    (small / "in" / "images" / "frame_00001.png").unlink()
    (small / "stages").mkdir()
    (small / "stages" / "capture.py").write_text((ROOT / "stages" / "capture.py").read_text())
    (small / "params.yaml").write_text(f"capture:\n  source: folder\n  folder: in\n  size: {RIG_SIZE}\n")
    proc = subprocess.run([sys.executable, "stages/capture.py", "--rig", "rig", "--rig-gt", "rig_gt",
                           "--heldout", "heldout", "--sheet", "sheet.png", "--sfm", "sfm", "--report", "reports"],
                          cwd=small, capture_output=True, text=True)
    lines = [ln for ln in proc.stderr.splitlines() if "pybullet build time" not in ln and "import capture" not in ln]
    assert proc.returncode == 2
    assert len(lines) == 1 and "frames[1]: image in/images/frame_00001.png not found" in lines[0], proc.stderr
    assert (small / "rig" / "keep.txt").read_text() == "earlier output"
    assert not (small / "rig_gt").exists() and not (small / "sheet.png").exists()
