"""End to end on a capture folder made the way a person's looks: `dvc repro` through evaluate.

Cameras on a rough hemisphere at varying distances with jitter and a little roll, a 96 x 72
OPENCV camera, RGBA frames on a textured backdrop: not the rig's layout. The pipeline must hold
frames out, score `capture_heldout` and `capture_composite`, and render no racecar test set.
"""

from __future__ import annotations

import json

import numpy as np
import pytest
from test_pipeline import _dvc, tiny_repo  # the tiny configuration and its helpers

from drwlc.capture.demo import make_demo_capture
from drwlc.capture.folder import heldout_frames
from drwlc.geometry.viewpoint import look_at_c2w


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
def repo(tmp_path_factory):
    capture = lambda dst: make_demo_capture(dst / "data" / "capture_in", count=30, width=96, height=72)  # noqa: E731
    return tiny_repo(tmp_path_factory.mktemp("folder_repo"),
                     {"capture": {"source": "folder", "folder": "data/capture_in"}}, prepare=capture)


def test_a_person_s_capture_runs_through_and_is_scored_on_its_own_heldout_frames(repo):
    rig = json.loads((repo / "data/rig/transforms.json").read_text())
    held = json.loads((repo / "data/heldout/transforms.json").read_text())
    n_held = int(round(0.15 * 30))  # capture.heldout_share of the 30 frames
    assert len(rig["frames"]) == 30 - n_held and len(held["frames"]) == n_held and held["source"] == "capture"
    assert set(rig["heldout_frames"]) == set(held["capture_frames"])
    nerf = json.loads((repo / "reports/nerf_fit/metrics.json").read_text())
    assert nerf["heldout_views"] == n_held and nerf["tree"]["psnr"] > 10.0
    sets = json.loads((repo / "data/test/sets.json").read_text())
    assert sets["sets"] == ["capture_heldout", "capture_composite"]
    assert not (repo / "data/test/clean").exists() and not (repo / "data/test/models").exists()
    metrics = json.loads((repo / "reports/evaluate/metrics.json").read_text())
    for model in ("learn", "check", "refined"):
        assert {"capture_heldout", "capture_composite"} <= set(metrics[model]), model
        assert not {"clean", "scenes", "shadows", "photos", "rooms_heldout"} & set(metrics[model]), model
    assert metrics["check"]["capture_heldout"]["theta_mean_deg"] is not None or \
        metrics["check"]["capture_heldout"]["found_share"] == 0
    assert "up to date" in _dvc(repo, "status")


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
