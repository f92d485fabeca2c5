"""label_boxes: Eqs. 3 and 4 on synthetic images with known answers, outputs, audit, stage."""

from __future__ import annotations

import csv
import importlib.util
import json
import os
import subprocess
import sys
from pathlib import Path

import cv2
import numpy as np
import pytest

from drwlc.core.config import from_params
from drwlc.core.errors import InputError
from drwlc.core.io import read_rgb, write_png
from drwlc.geometry.boxes import mask_to_box
from drwlc.labels.audit import audit_labels, true_boxes
from drwlc.labels.config import LabelBoxesConfig
from drwlc.labels.figure import labelled_figure
from drwlc.labels.label_set import build_coco, label_summary, label_watch, rejected_list
from drwlc.labels.morphology import LabelConfig, label_image, occupied_region
from drwlc.watch.render import render_views
from drwlc.watch.strategies import loop_viewpoints

ROOT = Path(__file__).resolve().parents[1]
S = 64


def white(rng, size=S, noise=10):
    """White backdrop with sensor-like noise: gray levels 246..255."""
    return np.repeat(255 - rng.integers(0, noise, (size, size, 1)), 3, 2).astype(np.uint8)


def with_square(img, x, y, w, h, rng, level=60):
    img = img.copy()
    img[y:y + h, x:x + w] = level + rng.integers(-10, 11, (h, w, 1))
    return img


def with_cluster(img, x, y, n=4, level=40):
    """A dark n x n speck cluster (floater noise) at (x, y)."""
    img = img.copy()
    img[y:y + n, x:x + n] = level
    return img


@pytest.fixture
def rng():
    return np.random.default_rng(0)


# ---- Eq. 3 -------------------------------------------------------------------------------

def test_occupied_region_exact_without_blur(rng):
    imgs = [with_square(white(rng), x, y, 16, 16, rng) for x, y in [(10, 20), (30, 20), (10, 34), (30, 30)]]
    mean = np.mean(imgs, axis=0)
    occ = occupied_region(mean, LabelConfig(blur_kernel=1))
    assert occ.box == [10.0, 20.0, 36.0, 30.0]  # the union of the footprints: x 10..46, y 20..50
    # Ratio 0.95 of the backdrop maximum and the equivalent absolute level agree.
    level = 0.95 * float(occ.gauss.max())
    assert occupied_region(mean, LabelConfig(blur_kernel=1, T_occ=level, T_occ_mode="absolute")).box == occ.box


def test_occupied_region_blurred_stays_close(rng):
    imgs = [with_square(white(rng), x, y, 16, 16, rng) for x, y in [(10, 20), (30, 20), (10, 34), (30, 30)]]
    box = occupied_region(np.mean(imgs, axis=0), LabelConfig()).box  # 5 x 5 Gaussian
    x, y, w, h = box
    assert 8 <= x <= 10 and 18 <= y <= 20 and 46 <= x + w <= 48 and 50 <= y + h <= 52


def test_occupied_region_polarity_ignores_rare_footprints(rng):
    """A place the object covers in 1 view of 30 is not occupied; the backdrop never is.

    (1 view in 30 darkens the mean by (255 - 40) / 30 = 7 levels, less than 5% of 255.)
    """
    imgs = [with_square(white(rng), 20, 20, 16, 16, rng) for _ in range(29)]
    imgs.append(with_cluster(white(rng), 52, 52, n=6))
    box = occupied_region(np.mean(imgs, axis=0), LabelConfig(blur_kernel=1)).box
    assert box == [20.0, 20.0, 16.0, 16.0]
    assert occupied_region(np.full((S, S, 3), 255.0), LabelConfig()).box is None


# ---- Eq. 4 -------------------------------------------------------------------------------

OCC = [20.0, 20.0, 20.0, 20.0]


def test_noisy_square_boxed_exactly(rng):
    img = with_square(white(rng), 20, 20, 20, 20, rng)
    lab = label_image(img, OCC, LabelConfig())
    assert lab.accepted and lab.box == [20.0, 20.0, 20.0, 20.0]
    assert lab.kernel == 3 and lab.ratio == 1.0 and lab.attempts == [(3, 1.0)]


def test_speck_cluster_needs_grown_kernel(rng):
    """A 4 x 4 cluster survives the 3 x 3 close (the ratio test fails), the 5 x 5 removes it."""
    img = with_cluster(with_square(white(rng), 20, 20, 20, 20, rng), 54, 54)
    cfg = LabelConfig(close_kernel=3, close_kernel_max=9)
    lab = label_image(img, OCC, cfg)
    k3_box = [20.0, 20.0, 38.0, 38.0]  # object + cluster: ratio 400 / 1444
    assert lab.attempts[0] == (3, pytest.approx(400 / 1444))
    assert lab.attempts[0][1] <= cfg.T_rect
    assert lab.accepted and lab.kernel == 5 and lab.box == OCC and lab.ratio == 1.0
    # With the 3 x 3 kernel only, the same image is rejected, never boxed with the cluster.
    only3 = label_image(img, OCC, LabelConfig(close_kernel=3, close_kernel_max=3))
    assert not only3.accepted and only3.box is None and "T_rect" in only3.reason
    assert mask_to_box(cv2.cvtColor(img, cv2.COLOR_RGB2GRAY) < 229.5) == k3_box


def test_image_that_never_passes_is_rejected(rng):
    """A dark blob wider than the largest kernel, outside the occupied region."""
    img = with_square(with_square(white(rng), 20, 20, 20, 20, rng), 44, 44, 18, 18, rng)
    lab = label_image(img, OCC, LabelConfig(close_kernel=3, close_kernel_max=15))
    assert not lab.accepted and lab.box is None
    assert [k for k, _ in lab.attempts] == [3, 5, 7, 9, 11, 13, 15]
    assert all(r <= 0.75 for _, r in lab.attempts)
    assert lab.reason.startswith("ratio never exceeded T_rect=0.75 with close kernels 3..15")


def test_object_outside_occupied_region_rejected(rng):
    img = with_square(white(rng), 40, 40, 16, 16, rng)
    lab = label_image(img, OCC, LabelConfig())
    assert not lab.accepted and "ratio never exceeded" in lab.reason


def test_all_white_rejected_no_foreground(rng):
    lab = label_image(white(rng), OCC, LabelConfig())
    assert not lab.accepted and lab.box is None and lab.reason.startswith("no foreground")
    lab = label_image(np.full((S, S, 3), 255, np.uint8), OCC, LabelConfig())
    assert not lab.accepted and lab.reason.startswith("no foreground")


def test_foreground_thinner_than_kernel_rejected(rng):
    img = white(rng)
    img[10:50, 30:32] = 30  # a 2-pixel line: no 3 x 3 kernel fits inside it
    lab = label_image(img, OCC, LabelConfig())
    assert not lab.accepted and lab.reason.startswith("foreground removed by close kernel 3")


def test_threshold_modes_on_a_gray_backdrop(rng):
    """Ratio levels follow the image's own maximum; absolute levels do not."""
    img = np.full((S, S, 3), 200, np.uint8)
    img[20:40, 20:40] = 50
    ratio = label_image(img, OCC, LabelConfig(T_single=0.9))  # level 180: the square
    assert ratio.accepted and ratio.box == OCC
    absolute = label_image(img, OCC, LabelConfig(T_single=229.5, T_single_mode="absolute"))
    assert not absolute.accepted  # level 229.5: the whole gray image is "object"
    assert absolute.attempts[0] == (3, pytest.approx(400 / S ** 2))
    dark_enough = label_image(img, OCC, LabelConfig(T_single=150, T_single_mode="absolute"))
    assert dark_enough.accepted and dark_enough.box == OCC


@pytest.mark.parametrize("kwargs,name", [
    ({"T_occ": 0.0}, "label_boxes.T_occ=0.0"),
    ({"T_occ": 1.2}, "label_boxes.T_occ=1.2"),
    ({"T_occ": 300, "T_occ_mode": "absolute"}, "label_boxes.T_occ=300"),
    ({"T_occ_mode": "relative"}, "label_boxes.T_occ_mode='relative'"),
    ({"T_single": -0.1}, "label_boxes.T_single=-0.1"),
    ({"T_single": 256, "T_single_mode": "absolute"}, "label_boxes.T_single=256"),
    ({"T_single": "high"}, "label_boxes.T_single='high'"),
    ({"T_rect": 1.0}, "label_boxes.T_rect=1.0"),
    ({"T_rect": 0}, "label_boxes.T_rect=0"),
    ({"close_kernel": 4}, "label_boxes.close_kernel=4"),
    ({"close_kernel": 0}, "label_boxes.close_kernel=0"),
    ({"close_kernel_max": 1}, "label_boxes.close_kernel_max=1 must be >= close_kernel=3"),
    ({"close_kernel_max": 10}, "label_boxes.close_kernel_max=10"),
    ({"close_kernel_step": 3}, "label_boxes.close_kernel_step=3"),
    ({"blur_kernel": 2}, "label_boxes.blur_kernel=2"),
    ({"blur_sigma": -1}, "label_boxes.blur_sigma=-1"),
    ({"close_kernel_shape": "disk"}, "label_boxes.close_kernel_shape='disk'"),
])
def test_threshold_validation(kwargs, name):
    with pytest.raises(InputError) as e:
        from_params(LabelConfig, kwargs, "label_boxes")
    assert str(e.value).startswith("params.yaml: " + name) and "\n" not in str(e.value)


def test_valid_edges_accepted():
    from_params(LabelConfig, {"T_occ": 1.0, "T_single": 255, "T_single_mode": "absolute", "T_rect": 0.99,
                              "close_kernel": 1, "close_kernel_max": 1, "blur_kernel": 1}, "label_boxes")
    assert LabelConfig(close_kernel=3, close_kernel_max=8).kernels() == [3, 5, 7]


@pytest.mark.parametrize("kwargs,name", [({"audit": "yes"}, "audit"), ({"figure_count": 0}, "figure_count"),
                                         ({"audit_object": 3}, "audit_object")])
def test_stage_option_validation(kwargs, name):
    with pytest.raises(InputError, match=f"label_boxes.{name}="):
        from_params(LabelBoxesConfig, kwargs, "label_boxes")


# ---- whole watch folders -------------------------------------------------------------------

def write_watch(folder: Path, images, viewpoints=None):
    """A watch folder as render_views writes it, from uint8 RGB images."""
    rows = []
    for i, img in enumerate(images):
        write_png(folder / f"images/{i:06d}.png", img)
        write_png(folder / f"alpha/{i:06d}.png", (img[..., 0] < 200).astype(np.uint8) * 255)
        vp = viewpoints[i] if viewpoints is not None else (float(i * 10 % 360), 30.0, 1.3)
        rows.append([i, f"images/{i:06d}.png", *vp])
    with open(folder / "viewpoints.csv", "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["index", "file_name", "theta", "phi", "gamma"])
        w.writerows(rows)
    (folder / "watch.json").write_text(json.dumps({"size": images[0].shape[0], "fov_deg": 40.0}))
    return folder


def test_label_watch_folder_end_to_end(tmp_path, rng):
    images = [with_square(white(rng), 20 + d, 20 + d, 20, 20, rng) for d in rng.integers(-1, 2, 30)]
    images.append(with_cluster(with_square(white(rng), 20, 20, 20, 20, rng), 54, 54))  # index 30
    images.append(np.full((S, S, 3), 255, np.uint8))  # index 31: all backdrop
    images.append(with_square(with_square(white(rng), 20, 20, 20, 20, rng), 44, 2, 18, 18, rng))  # 32
    write_watch(tmp_path, images)
    result = label_watch(tmp_path, LabelConfig(), progress=False)
    x, y, w, h = result.occ.box
    assert 17 <= x <= 20 and 17 <= y <= 20 and 40 <= x + w <= 44 and 40 <= y + h <= 44  # no specks in Occ
    assert result.labels[30].accepted and result.labels[30].kernel == 5 and result.labels[30].box == OCC
    assert [i for i, lab in enumerate(result.labels) if not lab.accepted] == [31, 32]

    coco = build_coco(result).to_dict()
    assert len(coco["images"]) == 31 and len(coco["annotations"]) == 31  # rejected images left out
    im, ann = coco["images"][0], coco["annotations"][0]
    assert im["file_name"] == "images/000000.png" and im["alpha_file"] == "alpha/000000.png"
    assert (im["width"], im["height"]) == (S, S)
    assert ann["image_id"] == im["id"] and ann["bbox"] == result.labels[0].box
    assert (ann["theta"], ann["phi"], ann["gamma"]) == (0.0, 30.0, 1.3)
    assert coco["annotations"][30]["theta"] == 300.0 and coco["annotations"][30]["close_kernel"] == 5
    for a in coco["annotations"]:
        bx, by, bw, bh = a["bbox"]
        assert bw > 0 and bh > 0 and bx >= 0 and by >= 0 and bx + bw <= S and by + bh <= S
    rejected = rejected_list(result)
    assert [r["file"] for r in rejected] == ["images/000031.png", "images/000032.png"]
    assert rejected[0]["reason"].startswith("no foreground")
    assert rejected[1]["reason"].startswith("ratio never exceeded T_rect")
    assert rejected[1]["theta"] == 320.0 and len(rejected[1]["attempts"]) == 7
    summary = label_summary(result)
    assert summary["n_accepted"] == 31 and summary["n_rejected"] == 2
    assert summary["share_grown_kernel"] == pytest.approx(1 / 31)

    labelled_figure(result, tmp_path / "reports/labelled.png", count=6)
    fig = read_rgb(tmp_path / "reports/labelled.png")
    assert fig.shape[0] > 100 and fig.shape[1] > 100


def test_label_watch_bad_sets(tmp_path, rng):
    empty = tmp_path / "empty"
    empty.mkdir()
    (empty / "viewpoints.csv").write_text("index,file_name,theta,phi,gamma\n")
    with pytest.raises(InputError, match="empty"):
        label_watch(empty, LabelConfig(), progress=False)
    mixed = write_watch(tmp_path / "mixed", [with_square(white(rng), 20, 20, 20, 20, rng),
                                             with_square(white(rng, size=48), 10, 10, 20, 20, rng)])
    with pytest.raises(InputError, match=r"000001\.png: render is 48x48 .* mixes render sizes"):
        label_watch(mixed, LabelConfig(), progress=False)
    blank = write_watch(tmp_path / "blank", [np.full((S, S, 3), 255, np.uint8)] * 3)
    with pytest.raises(InputError, match="no occupied region"):
        label_watch(blank, LabelConfig(), progress=False)
    (tmp_path / "missing").mkdir()
    write_watch(tmp_path / "missing", [with_square(white(rng), 20, 20, 20, 20, rng)] * 2)
    (tmp_path / "missing/images/000001.png").unlink()
    with pytest.raises(InputError, match=r"000001\.png: image not found"):
        label_watch(tmp_path / "missing", LabelConfig(), progress=False)
    none_pass = write_watch(tmp_path / "none", [with_square(white(rng), 0, 0, 60, 60, rng),
                                                with_square(white(rng), 4, 4, 60, 60, rng)])
    with pytest.raises(InputError, match="none of the 2 renders passed"):
        label_watch(none_pass, LabelConfig(T_rect=0.99, T_occ=0.5), progress=False)


# ---- audit ---------------------------------------------------------------------------------

def test_audit_labels_known_numbers():
    true = [[0, 0, 10, 10], [0, 0, 10, 10], [0, 0, 10, 10], [0, 0, 10, 10], None]
    pred = [[0, 0, 10, 10], [0, 0, 10, 5], None, [5, 5, 10, 10], None]
    m = audit_labels(pred, true)
    ious = [1.0, 0.5, 25 / 175]
    assert m["n_views"] == 5 and m["n_audited"] == 4 and m["n_no_object"] == 1 and m["n_false_boxes"] == 0
    assert m["box_iou_mean"] == pytest.approx(np.mean(ious))  # accepted only
    assert m["box_iou_mean_all"] == pytest.approx(sum(ious) / 4)  # the rejected one counts as 0
    assert m["box_iou_min"] == pytest.approx(25 / 175) and m["box_iou_median"] == pytest.approx(0.5)
    assert m["share_iou_ge_075"] == pytest.approx(1 / 4)
    assert m["share_iou_ge_075_accepted"] == pytest.approx(1 / 3)
    assert m["share_rejected"] == pytest.approx(2 / 5)
    assert audit_labels([[1, 1, 2, 2]], [None])["n_false_boxes"] == 1
    assert audit_labels([None], [[0, 0, 1, 1]])["box_iou_mean"] is None
    with pytest.raises(ValueError):
        audit_labels([None], [])


class DiscScene:
    """A fake NeRF and capture simulator drawing the same disc (see tests/test_watch.py)."""

    @staticmethod
    def masks(vp, size):
        vp = np.asarray(vp, dtype=np.float64)
        r = size * (0.08 + 0.2 * vp[:, 1] / 90.0)
        cx = size / 2 + 0.1 * size * np.cos(np.radians(vp[:, 0]))
        cy = size / 2 + 0.1 * size * np.sin(np.radians(vp[:, 0]))
        yy, xx = np.mgrid[0:size, 0:size] + 0.5
        return (xx - cx[:, None, None]) ** 2 + (yy - cy[:, None, None]) ** 2 <= r[:, None, None] ** 2

    def render_viewpoints(self, viewpoints, size, fov_deg, batch_size=None):
        mask = self.masks(viewpoints, size)
        rgb = np.ones((len(viewpoints), size, size, 3), np.float32)
        rgb[mask] = 0.3
        if batch_size is None:  # the simulator's API: uint8 rgb and bool masks
            return (rgb * 255).astype(np.uint8), mask
        return rgb, mask.astype(np.float32), np.zeros(mask.shape, np.float32)


def test_render_label_audit_round_trip(tmp_path):
    vp = loop_viewpoints(30, 30, 1.3)  # 48 views
    render_views(DiscScene(), vp, 48, 40.0, 16, tmp_path / "watch", progress=False)
    result = label_watch(tmp_path / "watch", LabelConfig(), progress=False)
    truth = true_boxes(DiscScene(), result.watch.viewpoints, 48, 40.0, batch_size=20, progress=False)
    assert truth == [mask_to_box(m) for m in DiscScene.masks(vp, 48)]
    m = audit_labels(result.boxes, truth)
    assert m["n_audited"] == 48 and m["share_rejected"] == 0.0
    # The close trims the disc's one-pixel tips, so boxes are a pixel short at most.
    assert m["box_iou_min"] > 0.85 and m["box_iou_mean"] > 0.9 and m["share_iou_ge_075"] == 1.0


def test_the_audit_on_two_workers_gives_one_workers_boxes():
    # Each forked worker opens its own simulator (pybullet's connection is its process's).
    vp = loop_viewpoints(30, 30, 1.3)
    one = true_boxes(DiscScene(), vp, 48, 40.0, batch_size=7, progress=False)
    two = true_boxes(DiscScene, vp, 48, 40.0, batch_size=7, progress=False, workers=2)
    assert one == two == [mask_to_box(m) for m in DiscScene.masks(vp, 48)]


# ---- the stage script ----------------------------------------------------------------------

def test_label_boxes_stage(tmp_path, rng):
    images = [with_square(white(rng), 20, 20, 20, 20, rng) for _ in range(6)] + [np.full((S, S, 3), 255, np.uint8)]
    write_watch(tmp_path / "watch", images)
    (tmp_path / "params.yaml").write_text("label_boxes:\n  T_occ: 0.95\n  T_rect: 0.75\n  audit: false\n"
                                          "  figure_count: 4\n")
    spec = importlib.util.spec_from_file_location("stage_label_boxes", ROOT / "stages/label_boxes.py")
    stage = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(stage)
    args = ["--params", str(tmp_path / "params.yaml"), "--watch", str(tmp_path / "watch"),
            "--labels", str(tmp_path / "labels"), "--reports", str(tmp_path / "reports"), "--no-progress"]
    stage.main(args)
    labels = json.loads((tmp_path / "labels/labels.json").read_text())
    assert len(labels["annotations"]) == 6 and labels["annotations"][0]["bbox"] == OCC
    assert json.loads((tmp_path / "labels/rejected.json").read_text())[0]["file"] == "images/000006.png"
    metrics = json.loads((tmp_path / "reports/metrics.json").read_text())
    assert metrics["n_rejected"] == 1 and metrics["share_rejected"] == pytest.approx(1 / 7)
    assert (tmp_path / "reports/labelled.png").stat().st_size > 1000

    # Bad input: one line on stderr naming the parameter, exit 2, earlier outputs untouched.
    before = (tmp_path / "labels/labels.json").read_bytes()
    (tmp_path / "params.yaml").write_text("label_boxes:\n  T_rect: 1.5\n  audit: false\n")
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")])}
    proc = subprocess.run([sys.executable, str(ROOT / "stages/label_boxes.py"), *args],
                          capture_output=True, text=True, cwd=tmp_path, env=env)
    assert proc.returncode == 2
    assert proc.stderr.strip().splitlines() == [f"{tmp_path / 'params.yaml'}: label_boxes.T_rect=1.5 must be in (0, 1)"]
    assert (tmp_path / "labels/labels.json").read_bytes() == before
    (tmp_path / "params.yaml").write_text("label_boxes:\n  T_rec: 0.5\n")
    with pytest.raises(SystemExit) as e:
        stage.run_stage(stage.main, args)
    assert e.value.code == 2
