"""benchmarks/objects.py without a pipeline run: the plan, the table from a fabricated `dvc exp
show --json` payload (tests/exp_show_payload.py), dashes where metrics are missing, and the
thumbnails rendered from the URDFs."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pybullet_data
import pytest
from exp_show_payload import evaluate_metrics, group, params_of, payload, rev  # puts the repository on sys.path

from benchmarks import experiments as ex
from benchmarks import objects
from drwlc.core.io import read_rgb

FILES = ex.METRICS_FILES
DASHES = (len(objects.COLUMNS) + 1) * " - |" + "\n"   # a row's metric cells and its run, all missing, to its end


def test_plan_puts_every_object_on_an_auto_rig_with_its_declared_symmetry():
    runs = objects.plan("full", [0])
    assert [name for name, _ in runs] == [f"obj-full-{n}-s0" for n in objects.NAMES]
    assert len({o.urdf for o in objects.OBJECTS}) == len(runs) >= 5
    by_name = {name: params_of(overrides) for name, overrides in runs}
    for obj in objects.OBJECTS:
        capture = by_name[f"obj-full-{obj.name}-s0"]["capture"]
        assert capture == {"object": obj.urdf, "radius": "auto", "symmetry": obj.symmetry}
        assert (Path(pybullet_data.getDataPath()) / obj.urdf).is_file()
    assert by_name["obj-full-table_square-s0"]["capture"]["symmetry"] == 2
    assert by_name["obj-full-mug-s0"]["capture"]["symmetry"] is None
    assert runs[0][1][:3] == ["capture.object=racecar/racecar.urdf", "capture.radius=auto", "capture.symmetry=null"]
    assert {"learn.seed=0", "check.seed=0", "watch.seed=0"} <= set(runs[0][1])
    assert len(runs[0][1]) == 6                              # full: nothing beyond the object and the seeds
    reduced = objects.plan("reduced", [0, 1], objects=("mug",))
    assert [name for name, _ in reduced] == ["obj-reduced-mug-s0", "obj-reduced-mug-s1"]
    assert {"nerf_fit.steps=500", "learn.steps=750", "check.steps=400", "learn.seed=1"} <= set(reduced[1][1])


def metrics_of(psnr: float, map_: float, refined: bool = False, symmetric: bool = False) -> dict:
    """Every metrics file the table reads, as the stages write them."""
    values = {("check", "clean", "map"): map_, ("check", "clean", "ap50"): 1.0,
              ("check", "clean", "theta_median_deg"): 40.0, ("check", "clean", "phi_median_deg"): 3.0,
              ("check", "scenes", "ap50"): 0.8, ("check", "scenes", "theta_median_deg"): 9.0,
              ("learn", "clean", "map"): map_ + 0.05}
    if refined:
        values.update({("refined", "clean", "theta_median_deg"): 1.5, ("refined", "clean", "phi_median_deg"): 1.25})
    if symmetric:
        values[("check", "clean", "theta_sym_median_deg")] = 2.0
    return {FILES["nerf_fit"]: {"tree": {"psnr": psnr, "mask_iou": 0.97}, "stage_seconds": 700.0},
            FILES["label_boxes"]: {"box_iou_mean": 0.98},
            FILES["evaluate"]: evaluate_metrics(values),
            FILES["learn"]: {"train_seconds": 740.0, "final_theta": 0.9}, FILES["check"]: {"seconds": 620.0}}


def experiment(profile: str, name: str, seed: int, metrics: dict, state="success", error=None) -> dict:
    """The payload group of the benchmark's run of object `name` at `seed`."""
    run_name, overrides = objects.plan(profile, [seed], objects=(name,))[0]
    return group(rev(run_name, params_of(overrides), metrics, f"2026-12-14T12:0{seed}:00", error), state)


def fabricated_table() -> str:
    groups = [experiment("full", "racecar", 0, metrics_of(27.0, 0.80)),
              experiment("full", "racecar", 1, metrics_of(28.0, 0.84)),
              experiment("full", "table_square", 0, metrics_of(25.0, 0.70, refined=True, symmetric=True)),
              # nerf_fit and label_boxes missing: their cells and the time are dashes
              experiment("full", "mug", 0, {FILES["evaluate"]: evaluate_metrics({("check", "clean", "map"): 0.6})}),
              # another profile's, newer: not in the full table
              experiment("reduced", "kuka", 0, metrics_of(20.0, 0.123)),
              # failed: never counts
              experiment("full", "teddy", 0, metrics_of(30.0, 0.456), state="failed", error={"msg": "failed"})]
    return objects.table(ex.experiments(payload(groups, {})), "full")


def test_table_has_a_row_an_object_over_its_seeds():
    text = fabricated_table()
    assert "Profile `full` of benchmarks/objects.py: params.yaml as is" in text and "Seeds: 0, 1" in text
    assert ("| ![racecar](objects/racecar.png) | racecar | `racecar/racecar.urdf` | - | 27.50 ± 0.50 "
            "| 0.970 ± 0.000 | 0.980 ± 0.000 | 0.820 ± 0.020 | 1.000 ± 0.000 | 40.00 ± 0.00 | - | 3.00 ± 0.00 | - | - "
            "| - | - | - | - | 0.800 ± 0.000 | 9.00 ± 0.00 | - | 0.870 ± 0.020 | 0.90 ± 0.00 | 34.3 ± 0.0 "
            "| obj-full-racecar-s") in text
    # Declared symmetry: theta modulo it, and the refined model's medians.
    assert ("| table_square | `table_square/table_square.urdf` | 2 | 25.00 | 0.970 | 0.980 | 0.700 | 1.000 | 40.00 "
            "| 2.00 | 3.00 | - | - | 1.50 | - | 1.25 | - | 0.800 | 9.00 | - | 0.750 | 0.90 | 34.3 "
            "| obj-full-table_square-s0 @ ") in text
    header = next(line for line in text.splitlines() if line.startswith("| | object |"))
    assert header.count("|") - 1 == 4 + len(objects.COLUMNS) + 1


def test_missing_metrics_and_objects_not_run_are_dashes():
    text = fabricated_table()
    assert "| mug | `objects/mug.urdf` | - |" + 3 * " - |" + " 0.600 |" + (len(objects.COLUMNS) - 4) * " - |" \
        + " obj-full-mug-s0 @ " in text
    assert "| a1 | `a1/a1.urdf` | - |" + DASHES in text                   # not run at all
    assert "| teddy | `teddy_vhacd.urdf` | - |" + DASHES in text            # failed
    assert "| kuka | `kuka_iiwa/model.urdf` | - |" + DASHES in text         # only another profile's run
    assert "0.123" not in text and "0.456" not in text


def test_table_command_writes_the_table_and_a_thumbnail_an_object(tmp_path, monkeypatch):
    groups = [experiment("full", "racecar", 0, metrics_of(27.0, 0.80))]
    monkeypatch.setattr(ex, "show", lambda all_commits=True: ex.experiments(payload(groups, {})))
    out = tmp_path / "reports" / "objects.md"
    objects.main(["table", "--out", str(out)])
    assert "| racecar | `racecar/racecar.urdf` | - | 27.00 |" in out.read_text()
    for obj in objects.OBJECTS:
        rgb = read_rgb(out.parent / "objects" / f"{obj.name}.png")
        object_pixels = (rgb < 240).any(-1)
        assert rgb.shape == (128, 128, 3) and 0.02 < object_pixels.mean() < 0.6, obj.name
        rows, cols = np.nonzero(object_pixels)
        assert abs(rows.mean() - 64) < 20 and abs(cols.mean() - 64) < 20, obj.name   # framed at the rig centre


def test_a_folders_run_is_a_row_with_its_fixed_radius_named(tmp_path, monkeypatch):
    import json

    import yaml

    folder = tmp_path / "clone"
    for path, data in metrics_of(29.0, 0.88, refined=True).items():
        (folder / path).parent.mkdir(parents=True, exist_ok=True)
        (folder / path).write_text(json.dumps(data))
    (folder / "params.yaml").write_text(yaml.safe_dump({"capture": {"object": "racecar/racecar.urdf", "radius": 1.3,
                                                                    "symmetry": None}, "learn": {"seed": 0}}))
    monkeypatch.setattr(ex, "show", lambda all_commits=True: [])
    out = tmp_path / "objects.md"
    objects.main(["table", "--out", str(out), "--folder", f"main={folder}"])
    line = next(x for x in out.read_text().splitlines() if "| racecar |" in x)
    assert "| 29.00 |" in line and "| 0.880 |" in line and line.endswith("capture.radius 1.3 (a folder's run) |")
    # Another object's overrides do not make a folder on a different URDF its row.
    assert "| a1 | `a1/a1.urdf` | - |" + DASHES in out.read_text()


def test_a_folder_without_a_finished_pipeline_is_refused(tmp_path):
    (tmp_path / "params.yaml").write_text("capture: {}\n")
    with pytest.raises(SystemExit, match="reports/evaluate/metrics.json: missing"):
        objects.main(["table", "--out", str(tmp_path / "o.md"), "--folder", f"x={tmp_path}"])
    assert not (tmp_path / "o.md").exists()
