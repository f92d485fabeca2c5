"""benchmarks/refine.py: its `-S refine.KEY=VALUE` overrides, its error summary (evaluate's
errors, wrap-aware), and its main on a fabricated set of two images of test_refine's toy
block, the detector stood in for by known detections."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import pytest
import yaml
from test_refine import TRUTH, ToyBlock, detection, picture

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # the benchmarks package
from benchmarks import refine as bench  # noqa: E402
from drwlc.core.errors import InputError  # noqa: E402
from drwlc.core.io import write_json, write_png  # noqa: E402
from drwlc.nerf.occupancy import OccupancyGrid  # noqa: E402
from drwlc.nerf.render import Renderer, SamplingConfig  # noqa: E402
from drwlc.nerf.tree import NerfTree  # noqa: E402

REFINE = {"rays": [300, 900], "blur": [1.5, 1.0], "iterations": [1, 1]}


def write_params(path, refine=REFINE):
    path.write_text(yaml.safe_dump({"refine": refine}))
    return path


def test_overrides_are_read_as_yaml_and_laid_over_params_yaml(tmp_path):
    params = write_params(tmp_path / "params.yaml")
    over = bench.refine_overrides(["refine.iterations=[6,5]", "refine.huber=0.5", "refine.align_box=false"])
    assert over == {"iterations": [6, 5], "huber": 0.5, "align_box": False}
    cfg = bench.refine_config(str(params), over)
    assert cfg.iterations == [6, 5] and cfg.huber == 0.5 and not cfg.align_box
    assert cfg.rays == [300, 900] and cfg.blur == [1.5, 1.0]          # the rest from params.yaml
    assert bench.refine_config(str(params), {}).iterations == [1, 1]


@pytest.mark.parametrize("items, message", [
    (["refine.nope=1"], "-S: refine.nope is not a known parameter (known: rays,"),
    (["refine.iterations=[6,5,3]"], "must be lists of one length"),    # params.yaml's rays and blur have two
    (["refine.damping=-1"], "-S: refine.damping=-1"),
])
def test_a_bad_override_is_refused_in_one_line(tmp_path, items, message):
    params = write_params(tmp_path / "params.yaml")
    with pytest.raises(InputError) as e:
        bench.refine_config(str(params), bench.refine_overrides(items))
    assert message in str(e.value) and "\n" not in str(e.value)


@pytest.mark.parametrize("item", ["iterations=[6,5]", "refine.iterations", "learn.epochs=3", "refine=1"])
def test_an_override_outside_the_refine_section_is_refused(item):
    with pytest.raises(InputError, match=r"refine\.KEY=VALUE"):
        bench.refine_overrides([item])


def test_error_summary_is_evaluates_wrap_aware_and_counts_the_found():
    ann = lambda i, theta, phi: {"image_id": i, "category_id": 1, "bbox": [10, 10, 20, 20],  # noqa: E731
                                 "theta": theta, "phi": phi, "gamma": 1.0}
    res = lambda i, theta, phi, box=(10, 10, 20, 20): {"image_id": i, "category_id": 1, "score": 0.9,  # noqa: E731
                                                         "bbox": list(box), "theta": theta, "phi": phi, "gamma": 1.0}
    labels = {"images": [{"id": i} for i in (1, 2, 3, 4)], "categories": [{"id": 1}],
              "annotations": [ann(1, 355.0, 30.0), ann(2, 10.0, 20.0), ann(3, 180.0, 40.0), ann(4, 0.0, 0.0)]}
    results = [res(1, 5.0, 32.0), res(2, 14.0, 20.0), res(3, 150.0, 46.0),
               res(4, 0.0, 0.0, box=(40, 40, 20, 20))]                  # image 4's box misses: not found
    out = bench.error_summary(labels, results)
    assert out["n_found"] == 3 and out["n_gt"] == 4
    assert out["theta_mean_deg"] == pytest.approx((10 + 4 + 30) / 3)     # 355 -> 5 is 10 degrees
    assert out["theta_median_deg"] == pytest.approx(10.0)
    assert out["phi_mean_deg"] == pytest.approx((2 + 0 + 6) / 3) and out["phi_median_deg"] == pytest.approx(2.0)
    sym = bench.error_summary(labels, results, symmetry=2)
    assert sym["theta_sym_mean_deg"] == pytest.approx((10 + 4 + 30) / 3)
    none = bench.error_summary(labels, [])
    assert none["n_found"] == 0 and none["theta_mean_deg"] is None


def toy_nerf(folder):
    """test_refine's toy block baked into a NerfTree, as nerf_fit leaves it in data/nerf."""
    occ = OccupancyGrid(ToyBlock.aabb, 20)
    occ.mask = (occ.centres().abs() < ToyBlock.half + occ.voxel).all(-1).reshape(occ.res)
    tree = NerfTree.bake(ToyBlock(), occ, 3)
    sampling = SamplingConfig(step=float(occ.voxel.min()), max_pivots=2)
    folder.mkdir(parents=True)
    tree.save(folder / "tree.pt", extra={"sampling": sampling.to_dict()})
    write_json(folder / "meta.json", {"sampling": sampling.to_dict(), "fov_deg": 40.0})
    return Renderer(tree, tree.occupancy, sampling, background=(1.0, 1.0, 1.0))


def test_main_times_and_scores_two_images_before_and_after_refinement(tmp_path, monkeypatch, capsys):
    renderer = toy_nerf(tmp_path / "nerf")
    image, box = picture(renderer)
    folder = tmp_path / "test" / "clean"
    for i in (0, 1):
        write_png(folder / f"{i:03d}.png", image)
    truth = {k: TRUTH[k] for k in ("theta", "phi", "gamma")}
    write_json(folder / "annotations.json", {
        "images": [{"id": 7 + i, "file_name": f"{i:03d}.png", "width": 64, "height": 64} for i in (0, 1)],
        "annotations": [{"id": i + 1, "image_id": 7 + i, "category_id": 1, "bbox": box, **truth} for i in (0, 1)],
        "categories": [{"id": 1, "name": "object"}]})
    # The detector stood in for: image 7's best detection 9 deg off in theta and -7 in phi, 8's -6 and 5.
    dets = {7: detection(box, 9.0, -7.0), 8: detection(box, -6.0, 5.0)}
    seen = []

    def fake_predict(model, images, top_k, image_ids):
        seen.append((len(images), top_k, list(image_ids)))
        return [{**dets[image_ids[0]], "image_id": image_ids[0]}]

    monkeypatch.setattr(bench, "load_model", lambda path: object())
    monkeypatch.setattr(bench, "predict", fake_predict)
    out = tmp_path / "bench.json"
    status = bench.main(["--params", str(write_params(tmp_path / "params.yaml")), "--model", "unused.pt",
                         "--nerf", str(tmp_path / "nerf"), "--test", str(tmp_path / "test"), "--sets", "clean",
                         "--count", "2", "--out", str(out), "-S", "refine.iterations=[8,8]"])
    assert status == 0 and seen == [(1, 1, [7]), (1, 1, [8])]             # the labels' ids, the best detection
    doc = json.loads(out.read_text())
    assert doc["overrides"] == {"iterations": [8, 8]} and doc["refine"]["iterations"] == [8, 8]
    assert doc["refine"]["rays"] == [300, 900]
    row = doc["clean"]
    before, after = row["unrefined"], row["refined"]
    aps = {k: before.pop(k) for k in ("map", "ap50", "ap75")}
    assert before == {"theta_mean_deg": 7.5, "theta_median_deg": 7.5, "phi_mean_deg": 6.0, "phi_median_deg": 6.0,
                      "n_found": 2, "n_gt": 2}
    # refit_box (the default): the refined boxes are the silhouette's at the refined pose, tighter
    # than the detections' (shifted by 2.5 px).
    assert aps["ap50"] == after["ap50"] == 1.0 and after["map"] > aps["map"]
    assert after["n_found"] == 2 and row["refined_share"] == 1.0
    for key in bench.ERROR_KEYS:
        assert after[key] < 0.5, (key, after)  # (iterations [1, 1] of the params file leave about 1 degree)
    assert row["refine_ms_median"] > 0 and row["inference_ms_median"] >= 0
    rows = doc["images"]["clean"]  # a row an object, for keep rules tried offline
    assert [r["image_id"] for r in rows] == [7, 8] and [r["theta_before"] for r in rows] == [9.0, 6.0]
    assert all(r["refined"] and r["theta_after"] < 0.5 and r["end_score"] > r["start_score"] for r in rows)
    line = capsys.readouterr().out.strip()
    assert line.startswith("clean: inference ") and "theta 7.50 -> " in line and "phi 6.00 -> " in line
    assert "(median 7.50 -> " in line and "2 of 2 objects found, 100% refined" in line and len(line.splitlines()) == 1
    assert f"mAP {aps['map']:.3f} -> {after['map']:.3f} (AP50 1.000 -> 1.000)" in line
