"""Camera files (both spellings and their pixel conventions) and a detection's pose in that camera."""

import json
import math
import re

import numpy as np
import pytest

from drwlc.core.errors import InputError
from drwlc.formats.camera_file import camera_dict, read_camera, read_frame_camera
from drwlc.geometry.detection_pose import add_Rt, detection_Rt, gamma_scale, model_camera
from drwlc.geometry.intrinsics import FrameCamera, Intrinsics, intrinsics_from_opencv
from drwlc.geometry.pose6d import Rt_to_pose, project
from drwlc.geometry.viewpoint import angle_error


def _write(tmp_path, doc, name="camera.json"):
    (tmp_path / name).write_text(json.dumps(doc))
    return tmp_path / name


def test_opencv_and_nerf_spellings_mean_their_tools_pixel_centres(tmp_path):
    # OpenCV (and BOP, ROS): the first pixel's centre is 0; the NeRF tools: 0.5.
    cv = read_camera(_write(tmp_path, {"fx": 500.0, "fy": 510.0, "cx": 319.5, "cy": 239.5, "width": 640,
                                       "height": 480, "k1": 0.0}))
    nerf = read_camera(_write(tmp_path, {"fl_x": 500.0, "fl_y": 510.0, "cx": 320.0, "cy": 240.0, "w": 640, "h": 480,
                                         "camera_angle_x": 1.1, "frames": []}))
    assert cv == nerf == Intrinsics(640, 480, 500.0, 510.0, 320.0, 240.0)
    assert np.allclose(cv.opencv_matrix(), [[500, 0, 319.5], [0, 510, 239.5], [0, 0, 1]])
    assert read_camera(_write(tmp_path, camera_dict(cv))) == cv
    assert intrinsics_from_opencv(cv.opencv_matrix().reshape(-1).tolist(), 640, 480) == cv


@pytest.mark.parametrize("doc, message", [
    ({"fx": 500, "fy": 500, "cx": 320, "width": 640, "height": 480}, "lacks cy"),
    ({"fl_x": 500, "cx": 320, "cy": 240, "w": 640, "h": 480}, "lacks fl_y"),
    ({}, "lacks fx, fy, cx, cy, width, height"),
    ({"fx": -5, "fy": 500, "cx": 320, "cy": 240, "width": 640, "height": 480}, "must be positive"),
    ({"fx": "500", "fy": 500, "cx": 320, "cy": 240, "width": 640, "height": 480}, "fx='500'"),
    ({"fx": 500, "fy": 500, "cx": 320, "cy": 240, "width": 640.5, "height": 480}, "width=640.5"),
    ({"fx": 500, "fy": 500, "cx": 900, "cy": 240, "width": 640, "height": 480}, "outside the 640x480 image"),
    ([1, 2], "expected a JSON object"),
])
def test_bad_camera_files_are_one_line_naming_the_file(tmp_path, doc, message):
    path = _write(tmp_path, doc)
    with pytest.raises(InputError, match=message) as e:
        read_camera(path)
    assert str(path) in str(e.value) and "\n" not in str(e.value)


def test_missing_or_unparsable_camera_file(tmp_path):
    with pytest.raises(InputError, match="camera file not found"):
        read_camera(tmp_path / "nope.json")
    (tmp_path / "bad.json").write_text("{fx: 1")
    with pytest.raises(InputError, match="does not parse"):
        read_camera(tmp_path / "bad.json")


PINHOLE = {"fx": 500.0, "fy": 510.0, "cx": 319.5, "cy": 239.5, "width": 640, "height": 480}


def test_opencv_distortion_as_keys_or_as_one_list(tmp_path):
    keys = read_frame_camera(_write(tmp_path, {**PINHOLE, "k1": -0.2, "k2": 0.05, "p1": 0.001}))
    assert keys.intrinsics == Intrinsics(640, 480, 500.0, 510.0, 320.0, 240.0)
    assert keys.distortion == (-0.2, 0.05, 0.001, 0.0, 0.0)  # OpenCV's order k1, k2, p1, p2, k3
    # cv2.calibrateCamera's dist_coeffs, ROS camera_info's D: 4 or 5 numbers in the same order.
    assert read_frame_camera(_write(tmp_path, {**PINHOLE, "D": [-0.2, 0.05, 0.001, 0.0, 0.0],
                                               "distortion_model": "plumb_bob"})) == keys
    assert read_frame_camera(_write(tmp_path, {**PINHOLE, "dist_coeffs": [-0.2, 0.05, 0.001, 0.0]})) == keys
    assert read_frame_camera(_write(tmp_path, {**PINHOLE, "k1": 0.0, "D": None})).distortion is None
    assert read_frame_camera(_write(tmp_path, camera_dict(keys))) == keys  # written back with its distortion
    assert read_frame_camera(_write(tmp_path, camera_dict(keys.intrinsics))) == FrameCamera(keys.intrinsics)
    # The pinhole reader does not drop a lens's distortion silently: it refuses the file.
    with pytest.raises(InputError, match="has lens distortion"):
        read_camera(_write(tmp_path, {**PINHOLE, "k1": -0.2}))


@pytest.mark.parametrize("extra, message", [
    ({"camera_model": "OPENCV_FISHEYE", "k1": 0.1}, "camera_model OPENCV_FISHEYE is not supported"),
    ({"distortion_model": "equidistant", "D": [0.1, 0, 0, 0]}, "distortion_model equidistant is not supported"),
    ({"k1": 0.1, "k4": 0.01}, "k4 (a fisheye or rational lens model) is not supported"),
    ({"D": [0.1, 0.0, 0.0, 0.0, 0.0, 0.01, 0.0, 0.0]}, "D must be a list of 4 or 5 numbers"),
    ({"dist_coeffs": 0.1}, "dist_coeffs must be a list of 4 or 5 numbers"),
    ({"D": [0.1, 0.0, 0.0, 0.0], "k1": 0.1}, "distortion given twice"),
    ({"k2": "0.1"}, "k2='0.1' must be a finite number"),
])
def test_a_lens_model_that_is_not_opencvs_is_refused_in_one_line(tmp_path, extra, message):
    path = _write(tmp_path, {**PINHOLE, **extra})
    with pytest.raises(InputError, match=re.escape(message)) as e:
        read_frame_camera(path)
    assert str(path) in str(e.value) and "\n" not in str(e.value)


class Model:
    fov_deg = 40.0


def test_gamma_scale_is_the_ratio_of_the_focal_lengths():
    for fov, (w, h) in ((40.0, (128, 128)), (20.0, (128, 128)), (60.0, (640, 480))):
        intr = Intrinsics.from_fov((w, h), fov)
        # The model's camera: its 40 degrees across the image's longer side.
        expected = (w / max(w, h)) * math.tan(math.radians(40.0) / 2) / math.tan(math.radians(fov) / 2)
        assert gamma_scale(Model(), intr) == pytest.approx(expected)
    assert gamma_scale(Model(), model_camera(Model(), 640, 480)) == pytest.approx(1.0)
    assert gamma_scale(object(), Intrinsics.from_fov(128, 40.0)) == 1.0  # unknown training camera
    assert model_camera(object(), 128, 128) is None


def test_a_detection_pose_sits_on_its_box_centre_with_its_viewpoint():
    intr = Intrinsics(640, 480, 500.0, 520.0, 300.0, 250.0)
    det = {"bbox": [400.0, 100.0, 60.0, 40.0], "theta": 123.0, "phi": 35.0, "gamma": 1.7}
    r, t = detection_Rt(det, intr)
    assert np.allclose(project(t, intr), [430.0, 120.0])
    assert np.linalg.norm(t) == pytest.approx(1.7)
    back = Rt_to_pose(r, t, intr)
    assert angle_error(float(back["theta"]), 123.0) < 1e-9 and float(back["phi"]) == pytest.approx(35.0)
    assert float(back["roll"]) == pytest.approx(0.0, abs=1e-9)
    add_Rt(det, intr)
    assert len(det["R"]) == 9 and np.allclose(np.reshape(det["R"], (3, 3)), r) and np.allclose(det["t"], t)


def test_results_get_R_t_in_their_images_camera():
    from drwlc.geometry.detection_pose import labels_intrinsics, with_Rt

    intr = Intrinsics.from_fov(128, 40.0)
    labels = {"images": [{"id": 3, "width": 128, "height": 128, "K": intr.opencv_matrix().tolist()}]}
    det = {"image_id": 3, "bbox": [50.0, 40.0, 20.0, 30.0], "theta": 10.0, "phi": 20.0, "gamma": 1.3}
    cams = labels_intrinsics(labels)
    assert cams == {3: intr}
    (out,) = with_Rt([det], cams, Model())  # the model's training camera is this one: gamma as is
    assert "R" not in det and out["gamma"] == pytest.approx(1.3)
    assert np.allclose(project(np.asarray(out["t"]), intr), [60.0, 55.0])
    (half,) = with_Rt([det], {3: Intrinsics.from_fov(128, 20.0)}, Model())
    assert half["gamma"] == pytest.approx(1.3 * gamma_scale(Model(), Intrinsics.from_fov(128, 20.0)))
