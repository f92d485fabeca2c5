"""The learn stage script end to end on a tiny config, and what its checkpoint records."""

import importlib.util
import json
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import torch
import yaml
from detr_toys import plain_augment

from drwlc.core.errors import InputError
from drwlc.core.io import read_rgb, write_png
from drwlc.core.stage import run_stage
from drwlc.detr.augment import augment
from drwlc.detr.checkpoint import read_model_checkpoint as read_checkpoint
from drwlc.detr.data import RenderDataset, render_meta
from drwlc.detr.inference import load_model, predict, predict_coco_set
from drwlc.detr.synthetic import write_synthetic_renders
from drwlc.formats.coco import CocoBuilder
from drwlc.geometry.detection_pose import gamma_scale
from drwlc.geometry.intrinsics import Intrinsics

REPO = Path(__file__).resolve().parents[1]

TINY = {
    "model": {"input_size": 32, "channels": [8, 8, 16, 16], "d_model": 16, "nhead": 2, "enc_layers": 1,
              "dec_layers": 1, "ffn_dim": 32, "num_queries": 3},
    "batch_size": 4, "steps": 4, "warmup_steps": 1, "checkpoint_every": 2, "log_every": 1, "lr": 1e-3,
    "nproc": 1,
}


@pytest.fixture(scope="module")
def workspace(tmp_path_factory):
    """A synthetic watch folder (renders, alpha, watch.json), its labels and a clean test set."""
    root = tmp_path_factory.mktemp("learn")
    watch = root / "watch"
    labels = write_synthetic_renders(watch, 8, size=48, seed=3)
    (watch / "watch.json").write_text(json.dumps({"size": 48, "fov_deg": 35.0, "count": 8}))
    test = root / "clean"
    coco = CocoBuilder()
    src = json.loads(labels.read_text())
    for im, ann in zip(src["images"][:4], src["annotations"][:4]):
        write_png(test / im["file_name"], read_rgb(watch / im["file_name"]))
        iid = coco.add_image(im["file_name"], 48, 48)
        coco.add_annotation(iid, ann["bbox"], ann["theta"], ann["phi"], ann["gamma"])
    coco.write(test / "annotations.json")
    params = root / "params.yaml"
    params.write_text(yaml.safe_dump({"learn": TINY, "other": {"x": 1}}))
    return root, labels, watch, test, params


def _run_stage(args, cwd):
    """The stage as DVC runs it: a fresh interpreter."""
    cmd = [sys.executable, str(REPO / "stages" / "learn.py"), *args, "--no-progress"]
    env = {"PYTHONPATH": str(REPO), "OMP_NUM_THREADS": "1", "PATH": "/usr/bin:/bin"}
    return subprocess.run(cmd, cwd=cwd, capture_output=True, text=True, timeout=300, env=env)


def _stage_in_process(args, capsys) -> tuple[int, str]:
    """The stage's `run_stage(main)` in this process (no interpreter start-up): (exit code, stderr)."""
    spec = importlib.util.spec_from_file_location("learn_stage", REPO / "stages" / "learn.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    capsys.readouterr()
    with pytest.raises(SystemExit) as exit_info:
        run_stage(module.main, [*args, "--no-progress"])
    return exit_info.value.code, capsys.readouterr().err


def test_stage_trains_and_resumes(workspace, capsys):
    root, labels, watch, test, params = workspace
    args = ["--params", str(params), "--labels", str(labels), "--watch", str(watch),
            "--out", str(root / "out"), "--resume-dir", str(root / "cache"), "--reports", str(root / "reports")]
    proc = _run_stage(args, root)
    assert proc.returncode == 0, proc.stderr[-2000:]
    state = read_checkpoint(root / "out" / "model.pt")
    assert state["step"] == 4
    assert state["meta"] == {"fov_deg": 35.0, "render_size": 48}
    assert state["model_config"]["input_size"] == 32
    metrics = json.loads((root / "reports" / "metrics.json").read_text())
    assert metrics["steps"] == 4 and metrics["n_train_images"] == 8 and metrics["train_seconds"] > 0
    assert np.isfinite(metrics["final_loss"]) and metrics["final_loss"] > 0
    curve = (root / "reports" / "live" / "plots" / "metrics" / "train" / "loss.tsv").read_text().split()
    assert [int(s) for s in curve[2::2]] == [1, 2, 3, 4]
    # A finished run leaves no resume cache: `dvc repro -f` (DVC removes the outputs first)
    # trains again, in another process, to the same bytes, and writes the curves again.
    assert not (root / "cache").exists()
    before = (root / "out" / "model.pt").read_bytes()
    shutil.rmtree(root / "out")
    shutil.rmtree(root / "reports")
    code, err = _stage_in_process(args, capsys)
    assert code == 0, err[-2000:]
    assert (root / "out" / "model.pt").read_bytes() == before
    assert (root / "reports" / "live" / "plots" / "metrics" / "train" / "loss.tsv").read_text().split() == curve
    again = json.loads((root / "reports" / "metrics.json").read_text())
    assert {k: v for k, v in again.items() if k != "train_seconds"} == \
        {k: v for k, v in metrics.items() if k != "train_seconds"}
    # A cache holding a finished run (a run killed after its last checkpoint) trains again too.
    (root / "cache").mkdir()
    shutil.copyfile(root / "out" / "model.pt", root / "cache" / "model.pt")
    code, err = _stage_in_process(args, capsys)
    assert code == 0 and "holds a finished run (4 steps); training again" in err
    assert (root / "out" / "model.pt").read_bytes() == before and not (root / "cache").exists()


def test_epochs_choose_the_steps_from_the_view_count(workspace, tmp_path, capsys):
    """learn.epochs = 1.5 over the 8 renders at batch 4: ceil(1.5 x 8 / 4) = 3 steps, recorded."""
    root, labels, watch, _, _ = workspace
    params = tmp_path / "params.yaml"
    params.write_text(yaml.safe_dump({"learn": {**TINY, "epochs": 1.5}}))
    args = ["--params", str(params), "--labels", str(labels), "--watch", str(watch), "--out", str(tmp_path / "out"),
            "--resume-dir", str(tmp_path / "cache"), "--reports", str(tmp_path / "reports")]
    code, err = _stage_in_process(args, capsys)
    assert code == 0, err[-2000:]
    state = read_checkpoint(tmp_path / "out" / "model.pt")
    assert state["step"] == 3 and state["config"]["steps"] == 3 and state["config"]["epochs"] == 1.5
    metrics = json.loads((tmp_path / "reports" / "metrics.json").read_text())
    assert metrics["steps"] == 3 and metrics["n_train_images"] == 8 and metrics["train_epochs"] == 1.5
    # Two epochs continue the finished 3-step run to ceil(2 x 8 / 4) = 4 steps.
    params.write_text(yaml.safe_dump({"learn": {**TINY, "epochs": 2}}))
    code, err = _stage_in_process(args, capsys)
    assert code == 0, err[-2000:]
    assert read_checkpoint(tmp_path / "out" / "model.pt")["step"] == 4


def test_steps_for_epochs():
    from drwlc.core.config import from_params
    from drwlc.detr.config import LearnConfig
    from drwlc.training.schedule import steps_for_epochs

    assert LearnConfig().epochs is None and LearnConfig(steps=1500).steps_for(144) == 1500  # default: steps
    fair = LearnConfig(epochs=180, batch_size=32)
    # Table 1's four view counts at 180 epochs (benchmarks/table1.py's fair profile).
    assert [fair.steps_for(n) for n in (144, 288, 252, 504)] == [810, 1620, 1418, 2835]
    assert fair.for_images(144).steps == 810 and fair.for_images(144).epochs == 180
    assert LearnConfig().for_images(144) == LearnConfig()
    assert steps_for_epochs(2.2, 100, 4) == 55      # 55.00000000000001 in floats: not 56
    assert steps_for_epochs(2.5, 3, 1) == 8 and steps_for_epochs(1e-6, 10, 32) == 1
    with pytest.raises(ValueError):
        steps_for_epochs(1, 0, 32)
    with pytest.raises(InputError, match=r"learn.epochs=0 must be a number in \[1e-06, inf\] or null"):
        from_params(LearnConfig, {"epochs": 0}, "learn")
    assert from_params(LearnConfig, {"epochs": 20}, "learn").steps_for(3420) == 2138  # Table 2's reduced profile


def test_stage_bad_params_one_line_and_nothing_written(workspace, tmp_path, capsys):
    root, labels, watch, test, _ = workspace
    params = tmp_path / "params.yaml"
    params.write_text(yaml.safe_dump({"learn": {**TINY, "lr": -1}}))
    args = ["--params", str(params), "--labels", str(labels), "--watch", str(watch), "--out", str(tmp_path / "out"),
            "--reports", str(tmp_path / "rep"), "--resume-dir", str(tmp_path / "cache")]
    code, err = _stage_in_process(args, capsys)
    assert code == 2
    assert err.strip().splitlines() == [f"{params}: learn.lr=-1 must be a number in [0, inf]"]
    assert not (tmp_path / "out").exists() and not (tmp_path / "rep").exists()
    params.write_text(yaml.safe_dump({"learn": TINY}))
    code, err = _stage_in_process([*args[:4], "--watch", str(tmp_path), *args[6:]], capsys)
    assert code == 2 and "no valid fov_deg" in err and len(err.strip().splitlines()) == 1
    assert not (tmp_path / "out").exists()


def test_checkpoint_meta_reaches_inference_and_gamma_scale(workspace):
    root, *_ = workspace
    model = load_model(root / "out" / "model.pt")
    assert model.fov_deg == 35.0 and model.render_size == 48
    # Same camera: no rescaling. A camera of half the focal length (wider fov) sees the object
    # half as large at a given distance, so the model's distance is halved.
    assert gamma_scale(model, Intrinsics.from_fov(64, 35.0)) == pytest.approx(1.0)
    f_model = 0.5 / np.tan(np.radians(35.0) / 2)
    wide = np.degrees(2 * np.arctan(0.5 / (f_model / 2)))
    assert gamma_scale(model, Intrinsics.from_fov(64, wide)) == pytest.approx(0.5)
    assert gamma_scale(model, None) == 1.0


def test_predict_coco_set_matches_predict(workspace):
    root, _, _, test, _ = workspace
    model = load_model(root / "out" / "model.pt")
    labels = json.loads((test / "annotations.json").read_text())
    results = predict_coco_set(model, labels, test, score_threshold=0.0, top_k=2, batch_size=3)
    images = [read_rgb(test / im["file_name"]) for im in labels["images"]]
    direct = predict(model, images, score_threshold=0.0, top_k=2, image_ids=[im["id"] for im in labels["images"]])
    assert len(results) == 8
    assert [r["image_id"] for r in results] == [r["image_id"] for r in direct]
    for a, b in zip(results, direct):
        assert a["bbox"] == pytest.approx(b["bbox"], abs=1e-4) and a["theta"] == pytest.approx(b["theta"], abs=1e-3)


def test_render_meta_reads_watch_then_labels(tmp_path):
    coco = CocoBuilder(info={"fov_deg": 50.0})
    coco.add_image("images/a.png", 96, 64)
    labels = coco.to_dict()
    assert render_meta(labels, tmp_path) == {"fov_deg": 50.0, "render_size": 96}
    (tmp_path / "watch.json").write_text(json.dumps({"fov_deg": 40.0}))
    assert render_meta(labels, tmp_path)["fov_deg"] == 40.0
    (tmp_path / "watch.json").write_text("{broken")
    with pytest.raises(InputError, match="watch.json: does not parse"):
        render_meta(labels, tmp_path)
    (tmp_path / "watch.json").unlink()
    labels["info"] = {}
    with pytest.raises(InputError, match="no valid fov_deg"):
        render_meta(labels, tmp_path)


def test_cached_dataset_item_equals_direct_augment(tmp_path):
    """The dataset's cached premultiplied layers give exactly what `augment` gives from the files."""
    labels = write_synthetic_renders(tmp_path, 3, size=40, seed=5)
    cfg = plain_augment(scale=[0.7, 1.4], shift=0.2, min_visible=0.0)
    ds = RenderDataset(labels, tmp_path, 32, cfg, seed=4)
    doc = json.loads(labels.read_text())
    for epoch in (0, 2):
        for i in range(3):
            image, target = ds[(i, epoch)]
            again, _ = ds[(i, epoch)]  # second read comes from the cache
            assert torch.equal(image, again)
            rgb = read_rgb(tmp_path / doc["images"][i]["file_name"]).astype(np.float32) / 255.0
            from drwlc.detr.data import read_alpha
            alpha = read_alpha(tmp_path / doc["images"][i]["alpha_file"])
            ann = doc["annotations"][i]
            out, _, boxes, poses, _ = augment(rgb, alpha, np.array([ann["bbox"]]),
                                              np.array([[ann["theta"], ann["phi"], ann["gamma"]]]),
                                              np.random.default_rng([4, epoch, i]), cfg, out_size=32)
            assert np.allclose(image.numpy().transpose(1, 2, 0), out, atol=1e-6)
            assert torch.allclose(target["pose"], torch.tensor(poses, dtype=torch.float32))
