"""BOP files round trip through our own readers on hand-made cases with a known R, t."""

import json

import numpy as np
import pytest

from drwlc.core.errors import InputError
from drwlc.core.io import write_png
from drwlc.formats.bop import (
    HEADER,
    bop_image_ids,
    read_models_info,
    read_results_csv,
    read_scene_camera,
    read_scene_gt,
    read_test_targets,
    result_rows,
    results_csv_text,
    write_bop_model,
    write_bop_set,
    write_results_csv,
)
from drwlc.formats.camera_file import read_camera
from drwlc.formats.coco import CocoBuilder
from drwlc.formats.ply import ObjectMesh, read_ply
from drwlc.geometry.intrinsics import Intrinsics
from drwlc.geometry.pose6d import rotation_about

# A known pose: 30 degrees about the camera's z, the object 1.2 m ahead, 10 cm right, 5 cm up.
R = rotation_about(np.array([0.0, 0.0, 1.0]), np.radians(30.0))
T = np.array([0.1, -0.05, 1.2])  # metres
INTR = Intrinsics(width=64, height=48, fx=80.0, fy=82.0, cx=33.0, cy=23.5)


def _result(image_id, score=0.8, r=R, t=T):
    return {"image_id": image_id, "category_id": 1, "bbox": [1.0, 2.0, 3.0, 4.0], "score": score, "theta": 0.0,
            "phi": 0.0, "gamma": 1.0, "R": r.reshape(-1).tolist(), "t": list(t)}


def test_results_csv_is_the_bop_toolkit_layout():
    rows = result_rows([_result(7)], {7: (2, 15)}, obj_id=5, times={7: 0.25})
    text = results_csv_text(rows)
    header, line = text.splitlines()
    assert header == HEADER == "scene_id,im_id,obj_id,score,R,t,time"
    fields = line.split(",")
    assert len(fields) == 7 and fields[:3] == ["2", "15", "5"] and float(fields[3]) == 0.8
    assert np.allclose(np.array(fields[4].split(), float).reshape(3, 3), R)  # row by row
    assert np.allclose(np.array(fields[5].split(), float), T * 1000.0)  # millimetres
    assert float(fields[6]) == 0.25


def test_results_csv_round_trip_and_one_time_an_image(tmp_path):
    r2 = rotation_about(np.array([1.0, 0.0, 0.0]), 0.3)
    results = [_result(1, 0.9), _result(1, 0.4, r2, T + 0.01), _result(2, 0.7)]
    ids = {1: (1, 10), 2: (1, 11)}
    write_results_csv(tmp_path / "r.csv", result_rows(results, ids, obj_id=1, times={1: 0.031, 2: 0.042}))
    back = read_results_csv(tmp_path / "r.csv")
    assert [(b["scene_id"], b["im_id"], b["obj_id"]) for b in back] == [(1, 10, 1), (1, 10, 1), (1, 11, 1)]
    assert np.array_equal(back[0]["R"], R) and np.array_equal(back[1]["R"], r2)  # repr: exact
    assert np.allclose(back[0]["t"], T * 1000.0, rtol=0, atol=1e-9)
    assert np.allclose(back[1]["t"], (T + 0.01) * 1000.0, rtol=0, atol=1e-9)
    assert back[0]["time"] == back[1]["time"] == 0.031 and back[2]["time"] == 0.042
    assert [b["score"] for b in back] == [0.9, 0.4, 0.7]


def test_results_csv_reader_names_the_bad_line(tmp_path):
    (tmp_path / "bad.csv").write_text(HEADER + "\n1,2,1,0.5,1 0 0 0 1 0 0 0 1,1 2 3,0.1\n1,2,1,0.5,1 0 0,1 2 3,0.1\n")
    with pytest.raises(InputError, match="line 3: R needs 9 numbers") as e:
        read_results_csv(tmp_path / "bad.csv")
    assert "\n" not in str(e.value)


def _hand_made_set(root):
    """A two-image COCO test set as the testsets stage writes it: one object with a known pose."""
    coco = CocoBuilder()
    k = INTR.opencv_matrix().tolist()
    for i in range(2):
        write_png(root / f"images/{i:05d}.png", np.full((48, 64, 3), 200, np.uint8))
        mask = np.zeros((48, 64), np.uint8)
        mask[10:20, 30:45] = 255  # 150 visible pixels
        write_png(root / f"masks/{i:05d}.png", mask)
        iid = coco.add_image(f"images/{i:05d}.png", 64, 48, mask_file=f"masks/{i:05d}.png", K=k)
        coco.add_annotation(iid, [30.0, 10.0, 15.0, 10.0], 0.0, 0.0, 1.2, visible_fraction=0.5,
                            amodal_bbox=[28.0, 8.0, 20.0, 14.0], R=R.reshape(-1).tolist(), t=T.tolist())
    coco.write(root / "annotations.json")


def test_scene_gt_and_camera_round_trip(tmp_path):
    _hand_made_set(tmp_path / "set")
    write_bop_set(tmp_path / "set", tmp_path / "bop", obj_id=3)
    scene = tmp_path / "bop" / "test" / "000001"
    gt = read_scene_gt(scene / "scene_gt.json")
    assert sorted(gt) == [1, 2]
    g = gt[1][0]
    assert g["obj_id"] == 3 and np.array_equal(g["cam_R_m2c"], R)
    assert np.allclose(g["cam_t_m2c"], T * 1000.0, rtol=0, atol=1e-9)
    cam = read_scene_camera(scene / "scene_camera.json")
    assert np.array_equal(cam[2]["cam_K"], INTR.opencv_matrix())
    # The camera of the dataset, read as a `drwlc detect --camera` file, is the images' camera.
    assert read_camera(tmp_path / "bop" / "camera.json") == INTR
    targets = read_test_targets(tmp_path / "bop" / "test_targets_bop19.json")
    assert targets == [{"im_id": 1, "inst_count": 1, "obj_id": 3, "scene_id": 1},
                       {"im_id": 2, "inst_count": 1, "obj_id": 3, "scene_id": 1}]
    info = json.loads((scene / "scene_gt_info.json").read_text())["1"][0]
    assert info["bbox_visib"] == [30, 10, 15, 10] and info["bbox_obj"] == [28, 8, 20, 14]
    assert info["px_count_visib"] == 150 and info["px_count_all"] == 300 and info["visib_fract"] == 0.5
    assert sorted(p.name for p in (scene / "rgb").iterdir()) == ["000001.png", "000002.png"]
    # Images in this layout get their BOP ids back from the path.
    assert bop_image_ids(sorted((scene / "rgb").iterdir())) == [(1, 1), (1, 2)]


def test_a_set_without_poses_is_refused_and_nothing_is_written(tmp_path):
    _hand_made_set(tmp_path / "set")
    doc = json.loads((tmp_path / "set" / "annotations.json").read_text())
    del doc["annotations"][1]["R"]
    (tmp_path / "set" / "annotations.json").write_text(json.dumps(doc))
    with pytest.raises(InputError, match="annotation 2 has no R, t"):
        write_bop_set(tmp_path / "set", tmp_path / "bop")
    assert not (tmp_path / "bop").exists()


def test_image_ids_from_paths(tmp_path):
    assert bop_image_ids(["a/000048/rgb/000123.png", "x/photo.jpg", "y/7.png"]) == [(48, 123), (1, 2), (1, 3)]
    with pytest.raises(InputError, match="scene 48 image 123"):
        bop_image_ids(["a/000048/rgb/000123.png", "b/000048/rgb/000123.png"])


def test_model_in_millimetres_with_models_info(tmp_path):
    corners = np.array([[x, y, z] for x in (-0.1, 0.1) for y in (-0.05, 0.05) for z in (0.0, 0.02)])
    faces = np.array([[0, 1, 3], [0, 3, 2], [4, 6, 7], [4, 7, 5], [0, 4, 5], [0, 5, 1],
                      [2, 3, 7], [2, 7, 6], [0, 2, 6], [0, 6, 4], [1, 5, 7], [1, 7, 3]])
    write_bop_model(tmp_path / "models", ObjectMesh(corners, faces), obj_id=1)
    info = read_models_info(tmp_path / "models" / "models_info.json")[1]
    assert info["diameter"] == pytest.approx(1000 * np.sqrt(0.2**2 + 0.1**2 + 0.02**2))
    assert (info["min_x"], info["min_y"], info["min_z"]) == pytest.approx((-100.0, -50.0, 0.0))
    assert (info["size_x"], info["size_y"], info["size_z"]) == pytest.approx((200.0, 100.0, 20.0))
    back = read_ply(tmp_path / "models" / "obj_000001.ply")
    assert np.allclose(np.sort(back.vertices, 0), np.sort(corners * 1000.0, 0), atol=1e-3)
    assert len(back.faces) == 12
