"""The evaluate library: PR curves from pycocotools, plot tables, the tables page, metric files."""

from __future__ import annotations

import json

import numpy as np
import pytest

from drwlc.core.errors import InputError
from drwlc.evaluation.scoring import pose_error_rows, precision_recall
from drwlc.evaluation.sets import EvalSet
from drwlc.evaluation.tables import (
    histogram_table,
    paper_setting,
    pr_table,
    progress_line,
    tables_markdown,
    write_metrics,
)


def labels(n=4):
    return {"images": [{"id": i + 1, "file_name": f"{i}.png", "width": 100, "height": 100} for i in range(n)],
            "annotations": [{"id": i + 1, "image_id": i + 1, "category_id": 1, "bbox": [10, 10, 40, 30],
                             "theta": 10.0 * i, "phi": 20.0, "gamma": 1.3} for i in range(n)],
            "categories": [{"id": 1, "name": "racecar"}]}


def result(image_id, bbox, score, theta=0.0):
    return {"image_id": image_id, "category_id": 1, "bbox": bbox, "score": score, "theta": theta, "phi": 20.0,
            "gamma": 1.3}


def test_precision_recall_of_half_the_objects_found():
    gt = labels(4)
    res = [result(1, [10, 10, 40, 30], 0.9), result(2, [10, 10, 40, 30], 0.8)]
    recall, precision = precision_recall(gt, res)
    assert recall.shape == precision.shape == (101,)
    assert np.all(precision[recall <= 0.5] == 1.0) and np.all(precision[recall > 0.5] == 0.0)


def test_pose_rows_plot_tables_and_tables_page(tmp_path):
    gt = labels(3)
    es = EvalSet("clean", [np.zeros((100, 100, 3), np.uint8)] * 3, gt)
    res = [result(1, [10, 10, 40, 30], 0.9, theta=358.0), result(2, [10, 10, 40, 30], 0.9, theta=13.0)]
    rows = pose_error_rows("check", es, res)
    assert [r["theta_err"] for r in rows] == pytest.approx([2.0, 3.0])  # wrap-aware: 358 vs 0
    hist = histogram_table(rows, "theta_err", 20.0, 10)
    assert sum(r["check_clean"] for r in hist) == 2 and hist[1]["check_clean"] == 2
    pr = pr_table({"check/clean": precision_recall(gt, res)})
    assert set(pr[0]) == {"recall", "check_clean"} and len(pr) == 101
    metrics = {"check": {"clean": {k: 0.5 for k in ("map", "ap50", "theta_mean_deg", "theta_median_deg",
                                                    "phi_mean_deg", "phi_median_deg", "gamma_rel_err",
                                                    "found_share", "images_per_s")}}}
    page = tables_markdown(metrics, "random", notes="n")
    # The paper's Table 2 random row after Checking beside ours, in every column it has.
    assert "| check | clean | 0.500 (0.850) | 0.500 | 0.500 (1.981) | 0.500 | 0.500 (0.977) |" in page
    assert "- (0.507)" in page  # no gamma_abs_err of ours: a dash, the paper's still beside it
    assert "0.500 (0.850)" not in tables_markdown(metrics, None)  # unknown strategy: no paper row
    assert "| learn | clean | 0.500 (0.772) |" in tables_markdown({"learn": metrics["check"]}, "loop")
    # The setting sentence: the run's watch views and the models' steps and R, beside the paper's.
    from types import SimpleNamespace

    models = {"learn": SimpleNamespace(trained_steps=900, training_config={"steps": 900, "epochs": 200}),
              "check": SimpleNamespace(trained_steps=800, training_config={"R": 2000})}
    setting = paper_setting({"strategy": "loop", "count": 144, "theta_step": 10, "phi_step": 30}, models)
    assert setting.startswith("ours: the loop strategy, 144 views (theta step 10, phi step 30 deg), learn 900 "
                              "steps, check 800 steps with R = 2000; the paper's: theta 2 / phi 5 deg (3420 views)")
    assert "Setting: " + setting in tables_markdown(metrics, "loop", setting)
    write_metrics(tmp_path / "m.json", metrics)
    assert json.loads((tmp_path / "m.json").read_text())["check"]["clean"]["map"] == 0.5
    metrics["check"]["clean"]["map"] = float("nan")
    with pytest.raises(InputError, match="non-finite"):
        write_metrics(tmp_path / "bad.json", metrics)


def test_progress_line_survives_a_set_where_nothing_was_found():
    """A model that finds no object on a set has no pose errors (None): evaluate must still print
    its line and go on (an objects-benchmark run crashed there)."""
    line = progress_line("check/scenes", {"map": 0.0, "ap50": 0.0, "theta_mean_deg": None,
                                             "phi_mean_deg": float("nan")})
    assert line == "evaluate: check/scenes: mAP 0.000, AP50 0.000, theta n/a deg, phi n/a deg"
    assert "theta 1.50 deg" in progress_line("x", {"map": 0.5, "ap50": 1.0, "theta_mean_deg": 1.5, "phi_mean_deg": 2})
