"""End to end on photos alone, taken the way a person takes them: `dvc repro` through evaluate.

A person-style capture (`drwlc.capture.demo.make_person_capture`, the tiny profile: 36 photos of
200 x 150): the object on a textured table in a room, a hand-held camera (distance, height, roll
and aim jittered), no poses and no masks. Structure from motion, orientation, masks from the
geometry, nerf_fit, watch, label_boxes, learn, check and evaluate on its held-out frames
(`capture_heldout`, `capture_composite`); no racecar test set is rendered. The renderer's truth
stays outside the repository: the pipeline never sees it.
"""

from __future__ import annotations

import json

import cv2
import numpy as np
import pytest
from tiny_pipeline import dvc, tiny_repo  # the tiny configuration and its helpers

from drwlc.capture.demo import make_demo_capture, make_person_capture
from drwlc.capture.folder import heldout_frames
from drwlc.geometry.viewpoint import look_at_c2w

PHOTOS = 36


def test_heldout_frames_spread_over_the_sphere_and_depend_on_the_poses_only():
    rng = np.random.default_rng(1)
    dirs = rng.normal(size=(40, 3))
    dirs[:, 2] = np.abs(dirs[:, 2])
    c2ws = np.stack([look_at_c2w(1.3 * d / np.linalg.norm(d), np.zeros(3)) for d in dirs])
    chosen = heldout_frames(c2ws, 0.15)
    assert len(chosen) == 6 and chosen == heldout_frames(c2ws, 0.15)
    picked = c2ws[chosen, :3, 3] / 1.3
    closest = min(np.degrees(np.arccos(np.clip(a @ b, -1, 1))) for i, a in enumerate(picked) for b in picked[i + 1:])
    assert closest > 30.0  # spread out, not neighbours
    assert heldout_frames(c2ws, 0.0) == []


@pytest.fixture(scope="module")
def truth(tmp_path_factory):
    return tmp_path_factory.mktemp("truth")


@pytest.fixture(scope="module")
def repo(tmp_path_factory, truth):
    def capture(dst):
        make_person_capture(dst / "data" / "capture_in", truth, count=PHOTOS, width=200, height=150)

    return tiny_repo(tmp_path_factory.mktemp("photos_repo"),
                     {"capture": {"source": "photos", "folder": "data/capture_in"}}, prepare=capture)


def test_photos_alone_run_through_and_are_scored_on_their_own_heldout_frames(repo, truth):
    sfm = json.loads((repo / "reports/capture/sfm.json").read_text())
    assert sfm["source"] == "photos" and sfm["photos"] == PHOTOS and sfm["registered_share"] >= 0.9
    assert sfm["orientation"]["up_from"] == "table plane" and sfm["masks"]["from"] == "geometry"
    for figure in ("cameras.png", "masks.png", "contact_sheet.png"):
        assert (repo / "reports/capture" / figure).stat().st_size > 10000, figure
    # The masks cut from the geometry against the renderer's (which the pipeline never saw).
    ious = []
    for mask_path in sorted((repo / "data/sfm/masks").glob("*.png")):
        cut = cv2.imread(str(mask_path), cv2.IMREAD_GRAYSCALE) >= 128
        true = cv2.imread(str(truth / "masks" / mask_path.name), cv2.IMREAD_GRAYSCALE) > 127
        ious.append((cut & true).sum() / (cut | true).sum())
    assert len(ious) == sfm["registered"] and np.mean(ious) > 0.75, np.mean(ious)
    rig = json.loads((repo / "data/rig/transforms.json").read_text())
    held = json.loads((repo / "data/heldout/transforms.json").read_text())
    n_held = int(round(0.15 * sfm["registered"]))  # capture.heldout_share of the registered photos
    assert len(rig["frames"]) == sfm["registered"] - n_held and len(held["frames"]) == n_held
    assert held["source"] == "capture" and set(rig["heldout_frames"]) == set(held["capture_frames"])
    nerf = json.loads((repo / "reports/nerf_fit/metrics.json").read_text())
    assert nerf["heldout_views"] == n_held and nerf["tree"]["psnr"] > 10.0
    sets = json.loads((repo / "data/test/sets.json").read_text())
    assert sets["sets"] == ["capture_heldout", "capture_composite"]
    assert not (repo / "data/test/clean").exists() and not (repo / "data/test/models").exists()
    metrics = json.loads((repo / "reports/evaluate/metrics.json").read_text())
    for model in ("learn", "check", "refined"):
        assert {"capture_heldout", "capture_composite"} <= set(metrics[model]), model
        assert not {"clean", "scenes", "shadows", "photos", "rooms_heldout"} & set(metrics[model]), model
    assert "up to date" in dvc(repo, "status")


def test_a_capture_too_small_to_hold_frames_out_is_one_line_and_writes_nothing(tmp_path):
    from drwlc.capture.folder import import_capture
    from drwlc.core.errors import InputError

    make_demo_capture(tmp_path / "in", count=8, width=48, height=36)
    with pytest.raises(InputError, match=r"in/transforms.json: 8 frames, too few to hold any out "
                                         r".* capture.heldout_share: 0"):
        import_capture(tmp_path / "in", tmp_path / "rig", 32, 40.0, tmp_path / "heldout", 0.15)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["in"]
    import_capture(tmp_path / "in", tmp_path / "rig", 32, 40.0, tmp_path / "heldout", 0.0)  # none held out: fine
    assert (tmp_path / "heldout" / "NO_GROUND_TRUTH").is_file()
