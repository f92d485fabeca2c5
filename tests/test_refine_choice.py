"""benchmarks/refine_choice.py on a fabricated refine.py result: the run's own margin gives the
run's choice, a smaller one switches, the oracle takes the candidate nearest the truth, and a
pick that does not beat the unrefined pose falls back to it."""

from __future__ import annotations

import json

import numpy as np
import pytest

from benchmarks import refine_choice


def image(image_id, before, candidates, start=0.5):
    return {"image_id": image_id, "theta_before": before, "theta_after": 0.0,
            "scores": {"start": {"robust": start}, "candidates": candidates}}


def candidate(theta, robust, ncc, census=0.0):
    return {"theta": theta, "robust": robust, "ncc": ncc, "census": census}


IMAGES = [
    # The detection's candidate (first) is 20 off; another 1 off scores 0.03 higher.
    image(1, 25.0, [candidate(30.0, 0.70, 0.9, census=0.5), candidate(11.0, 0.73, 0.8, census=0.1)]),
    # No candidate beats the unrefined pose: its error (7) stands whatever the rule.
    image(2, 7.0, [candidate(100.0, 0.40, 0.99)], start=0.6),
]
TRUTH = {1: {"theta": 10.0}, 2: {"theta": 93.0}}


def test_rules_and_oracle():
    errors = lambda choose: list(refine_choice.set_errors(IMAGES, TRUTH, choose)[:, 0])  # noqa: E731
    assert errors(refine_choice.by_margin(0.05)) == [20.0, 7.0]
    assert errors(refine_choice.by_margin(0.02)) == [1.0, 7.0]
    assert errors(refine_choice.rules([0.05])["ncc"]) == [20.0, 7.0]
    assert errors(None) == [1.0, 7.0]  # the oracle: the nearest candidate
    # robust + census: the detection's candidate (0.70 + 0.5) now beats the other (0.73 + 0.1),
    # and a pick is kept only if its sum beats the unrefined pose's (0.5 + 0 here).
    assert errors(refine_choice.rules([], ["robust+census"])["robust+census"]) == [20.0, 7.0]
    assert errors(refine_choice.rules([], ["robust-1*census"])["robust-1*census"]) == [1.0, 7.0]


def test_a_weighted_sum_reads_signs_weights_and_names():
    value = refine_choice.weighted_sum("robust + 0.5*census - 2*edges")
    assert value({"robust": 1.0, "census": 1.0, "edges": 0.25}) == 1.0
    assert refine_choice.weighted_sum("-robust")({"robust": 2.0}) == -2.0
    assert refine_choice.weighted_sum("1e-1*template")({"template": 10.0}) == 1.0
    with pytest.raises(SystemExit, match="--scores robust\\*: read as"):
        refine_choice.weighted_sum("robust*")


def test_the_command_prints_a_line_a_set(tmp_path, capsys):
    (tmp_path / "test" / "scenes").mkdir(parents=True)
    (tmp_path / "test" / "scenes" / "annotations.json").write_text(json.dumps(
        {"annotations": [{"image_id": k, **v} for k, v in TRUTH.items()]}))
    (tmp_path / "out.json").write_text(json.dumps({"images": {"scenes": IMAGES}}))
    assert refine_choice.main([str(tmp_path / "out.json"), "--test", str(tmp_path / "test")]) == 0
    line = capsys.readouterr().out.strip()
    assert line.startswith("scenes: margin 0.05 13.50 (13.50) | margin 0.02 4.00 (4.00)") and "oracle 4.00 (4.00)" in line


def test_the_rotation_oracle_takes_the_least_rotation_error_not_the_nearest_theta():
    turned = np.array([[1.0, 0.0, 0.0], [0.0, 0.5, -np.sqrt(0.75)], [0.0, np.sqrt(0.75), 0.5]])  # 60 deg about x
    right_theta = {"theta": 10.0, "robust": 0.7, "ncc": 0.0, "R": turned.ravel().tolist()}
    right_pose = {"theta": 15.0, "robust": 0.6, "ncc": 0.0, "R": np.eye(3).ravel().tolist()}
    images = [{"image_id": 1, "theta_before": 30.0, "theta_after": 0.0,
               "scores": {"start": {"robust": 0.1, "R": np.eye(3).ravel().tolist()},
                          "candidates": [right_theta, right_pose]}}]
    truth = {1: {"theta": 10.0, "R": np.eye(3).ravel().tolist()}}
    assert np.allclose(refine_choice.set_errors(images, truth, None), [[0.0, 60.0]])
    assert np.allclose(refine_choice.set_errors(images, truth, "rotation"), [[5.0, 0.0]])
