"""Your own test images (evaluate.extra_sets): COCO with or without poses, BOP, and bad input."""

from __future__ import annotations

import json
import shutil

import numpy as np
import pytest

from drwlc.core.config import from_params
from drwlc.core.errors import InputError
from drwlc.evaluation.config import EvaluateConfig
from drwlc.evaluation.metrics import score
from drwlc.evaluation.sets import load_user_sets
from drwlc.formats.bop import write_bop_set
from drwlc.formats.user_sets import load_extra_set
from drwlc.sim.rooms import SceneSetConfig
from drwlc.testsets.clean import make_clean_test

OBJ = "racecar/racecar.urdf"


@pytest.fixture(scope="module")
def clean(tmp_path_factory):
    root = tmp_path_factory.mktemp("extra")
    make_clean_test(SceneSetConfig(size=40, seed=3), 4, root / "clean", OBJ)
    return root


def _coco(clean, tmp_path, edit=None):
    dst = tmp_path / "mine"
    shutil.copytree(clean / "clean", dst)
    doc = json.loads((dst / "annotations.json").read_text())
    if edit:
        edit(doc)
    (dst / "annotations.json").write_text(json.dumps(doc))
    return dst


def test_coco_pose_from_R_t_and_K_is_the_labelled_viewpoint(clean, tmp_path):
    truth = json.loads((clean / "clean" / "annotations.json").read_text())

    def drop_viewpoint(doc):
        for a in doc["annotations"]:
            for k in ("theta", "phi", "gamma"):
                a.pop(k)
    labels = load_extra_set(_coco(clean, tmp_path, drop_viewpoint))
    for a, b in zip(labels["annotations"], truth["annotations"]):
        assert a["theta"] == pytest.approx(b["theta"], abs=1e-6) and a["phi"] == pytest.approx(b["phi"], abs=1e-6)
        assert a["gamma"] == pytest.approx(b["gamma"], rel=1e-9)


def test_boxes_alone_score_detection_and_no_pose(clean, tmp_path):
    def boxes_only(doc):
        for a in doc["annotations"]:
            for k in ("theta", "phi", "gamma", "R", "t", "area", "iscrowd"):
                a.pop(k, None)
            a["category_id"] = 7  # whatever the labelling tool called the object
    labels = load_extra_set(_coco(clean, tmp_path, boxes_only))
    results = [{"image_id": a["image_id"], "category_id": 1, "bbox": a["bbox"], "score": 0.9,
                "theta": 0.0, "phi": 0.0, "gamma": 1.0} for a in labels["annotations"]]
    m = score(labels, results)
    assert m["ap50"] == pytest.approx(1.0) and m["found_share"] == 1.0 and m["theta_mean_deg"] is None


def test_bop_scene_reads_as_the_coco_set_it_was_written_from(clean, tmp_path):
    write_bop_set(clean / "clean", tmp_path / "bop")
    scene = next(p for p in (tmp_path / "bop").rglob("scene_gt.json")).parent
    labels = load_extra_set(scene.parent)  # a split folder of scenes
    truth = json.loads((clean / "clean" / "annotations.json").read_text())
    assert len(labels["annotations"]) == len(truth["annotations"])
    for a, b in zip(labels["annotations"], truth["annotations"]):
        assert np.allclose(a["bbox"], b["bbox"], atol=1.0)
        assert a["theta"] == pytest.approx(b["theta"], abs=1e-4) and a["phi"] == pytest.approx(b["phi"], abs=1e-4)


def test_user_sets_are_the_folders_named(clean, tmp_path):
    _coco(clean, tmp_path)
    cfg = from_params(EvaluateConfig, {"extra_sets": ["mine"]}, "evaluate")
    (sets,) = load_user_sets(cfg, tmp_path)
    assert sets.name == "mine" and len(sets.images) == 4
    with pytest.raises(InputError, match="evaluate.extra_sets names a folder that is not there"):
        load_user_sets(from_params(EvaluateConfig, {"extra_sets": ["yours"]}, "evaluate"), tmp_path)


@pytest.mark.parametrize("edit, message", [
    (lambda d: d["annotations"][0].pop("bbox"), r"annotation 1 lacks bbox"),
    (lambda d: d["annotations"][1].update(bbox=[1, 2, 0, 5]), r"annotation 2: needs a bbox"),
    (lambda d: d["annotations"][0].update(R=[1, 0, 0, 0, 1, 0, 0, 0, 2]), r"annotation 1 R: .*not a rotation"),
    (lambda d: d["images"][0].update(file_name="images/gone.png"), r"image 1: .*gone.png not found"),
])
def test_bad_input_names_the_file(clean, tmp_path, edit, message):
    with pytest.raises(InputError, match=message):
        load_extra_set(_coco(clean, tmp_path, edit))


def test_a_folder_of_neither_layout_is_refused(tmp_path):
    (tmp_path / "photos").mkdir()
    with pytest.raises(InputError, match=r"photos: neither a COCO set .* nor a BOP scene"):
        load_extra_set(tmp_path / "photos")
    with pytest.raises(Exception, match="extra_sets"):
        from_params(EvaluateConfig, {"extra_sets": ["clean"]}, "evaluate")
