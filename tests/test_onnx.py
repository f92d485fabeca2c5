"""ONNX export: onnxruntime and torch agree on an untrained model; bad exports write nothing."""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch
from detr_toys import write_learn_checkpoint

from drwlc.cli import parser as cli
from drwlc.core.errors import InputError
from drwlc.core.io import write_png
from drwlc.detr.inference import load_model, predict
from drwlc.detr.onnx import OUTPUTS, export_checkpoint, export_onnx, load_onnx

TINY_MODEL = {"input_size": 32, "channels": [8, 8, 16], "d_model": 16, "nhead": 2, "ffn_dim": 32,
              "num_queries": 3, "enc_layers": 1, "dec_layers": 2, "gamma_ref": 1.3}
TOLERANCE = 1e-4  # the bound on boxes and pose outputs


@pytest.fixture(scope="module")
def exported(tmp_path_factory):
    root = tmp_path_factory.mktemp("onnx")
    write_learn_checkpoint(root / "model.pt", TINY_MODEL, step=3, categories=[{"id": 7, "name": "racecar"}],
                           meta={"fov_deg": 40.0, "render_size": 64})
    export_checkpoint(root / "model.pt", root / "model.onnx")
    return root


@pytest.mark.parametrize("batch", [1, 5])
def test_onnxruntime_agrees_with_torch(exported, batch):
    model = load_model(exported / "model.pt")
    runner = load_onnx(exported / "model.onnx")
    x = torch.rand(batch, 3, 32, 32, generator=torch.Generator().manual_seed(batch))
    with torch.no_grad():
        want = model(x)
    got = runner(x)
    for key in OUTPUTS:
        assert got[key].shape == want[key].shape  # the batch axis is dynamic
        assert (got[key] - want[key]).abs().max().item() <= TOLERANCE, key
    assert torch.allclose(runner.decode_pose(got["pred_pose"]), model.decode_pose(want["pred_pose"]), atol=1e-3)


def test_the_onnx_file_carries_what_inference_needs(exported):
    runner = load_onnx(exported / "model.onnx")
    assert runner.category_ids == [7] and runner.fov_deg == 40.0 and runner.trained_steps == 3
    assert runner.config["input_size"] == 32 and runner.num_classes == 1


def test_predict_gives_the_same_results_with_either_runtime(exported):
    rng = np.random.default_rng(0)
    images = [rng.integers(0, 255, (40, 70, 3), dtype=np.uint8), rng.integers(0, 255, (32, 32, 3), dtype=np.uint8)]
    a = predict(load_model(exported / "model.pt"), images, score_threshold=0.0, top_k=3)
    b = predict(load_onnx(exported / "model.onnx"), images, score_threshold=0.0, top_k=3)
    assert [r["image_id"] for r in a] == [r["image_id"] for r in b]
    for ra, rb in zip(a, b):
        assert ra["category_id"] == rb["category_id"] == 7
        assert np.allclose(ra["bbox"], rb["bbox"], atol=1e-3) and abs(ra["score"] - rb["score"]) < 1e-4
        assert np.allclose([ra["phi"], ra["gamma"]], [rb["phi"], rb["gamma"]], atol=1e-3)


def test_detect_with_onnx(exported, tmp_path):
    write_png(tmp_path / "in" / "a.png", np.full((32, 48, 3), 128, np.uint8))
    out = tmp_path / "pred.json"
    assert cli.main(["detect", str(tmp_path / "in"), "--onnx", str(exported / "model.onnx"), "--out", str(out),
                     "--score-threshold", "0"]) == 0
    onnx_results = json.loads(out.read_text())
    assert cli.main(["detect", str(tmp_path / "in"), "--model", str(exported / "model.pt"), "--out", str(out),
                     "--score-threshold", "0"]) == 0
    torch_results = json.loads(out.read_text())
    assert len(onnx_results) == len(torch_results) == 1
    assert np.allclose(onnx_results[0]["t"], torch_results[0]["t"], atol=1e-4)  # R, t from the training camera


def test_a_model_that_cannot_be_exported_writes_nothing(exported, tmp_path, monkeypatch):
    def fail(*args, **kwargs):
        raise RuntimeError("Unsupported: ONNX export of operator foo\nsecond line")

    monkeypatch.setattr(torch.onnx, "export", fail)
    with pytest.raises(InputError, match="cannot be exported to ONNX") as e:
        export_onnx(load_model(exported / "model.pt"), tmp_path / "m.onnx")
    assert "\n" not in str(e.value)
    assert list(tmp_path.iterdir()) == []


def test_export_command_bad_input_is_one_line_exit_2(tmp_path, capsys):
    (tmp_path / "not_a_model.pt").write_bytes(b"not a checkpoint")
    for model in (tmp_path / "missing.pt", tmp_path / "not_a_model.pt"):
        status = cli.main(["export", "--onnx", str(tmp_path / "m.onnx"), "--model", str(model)])
        err = capsys.readouterr().err.strip()
        assert status == 2 and err.count("\n") == 0 and str(model) in err
    assert not (tmp_path / "m.onnx").exists()


@pytest.mark.filterwarnings("ignore::DeprecationWarning")
def test_an_onnx_file_not_from_drwlc_export_is_refused(tmp_path):
    torch.onnx.export(torch.nn.Linear(2, 2), (torch.zeros(1, 2),), str(tmp_path / "plain.onnx"), dynamo=False,
                      input_names=["images"])
    with pytest.raises(InputError, match="not a drwlc export"):
        load_onnx(tmp_path / "plain.onnx")
    (tmp_path / "junk.onnx").write_bytes(b"junk")
    with pytest.raises(InputError, match="onnxruntime cannot load"):
        load_onnx(tmp_path / "junk.onnx")
