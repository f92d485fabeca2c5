"""Training: exact resume, non-finite loss handling, logging, config checks; inference."""

import json

import numpy as np
import pytest
import torch

from drwlc.core.errors import InputError
from drwlc.detr import criterion as criterion_module
from drwlc.detr.checkpoint import read_model_checkpoint as read_checkpoint
from drwlc.detr.config import LearnConfig
from drwlc.detr.inference import load_model, predict
from drwlc.detr.synthetic import write_synthetic_renders
from drwlc.detr.train import learn_config, train
from drwlc.training.checkpoint import weights_fingerprint
from drwlc.training.step import NonFiniteLossError

TINY = {
    "model": {"input_size": 32, "channels": [8, 8, 16, 16], "d_model": 16, "nhead": 2, "enc_layers": 1,
              "dec_layers": 2, "ffn_dim": 32, "num_queries": 3, "dropout": 0.1},
    "batch_size": 4, "steps": 8, "warmup_steps": 2, "checkpoint_every": 2, "log_every": 2, "lr": 1e-3,
}


@pytest.fixture(scope="module")
def renders(tmp_path_factory):
    root = tmp_path_factory.mktemp("renders")
    return write_synthetic_renders(root, 10, size=48, seed=0), root


def test_resume_equals_straight_run(renders, tmp_path):
    labels, root = renders
    straight = train(TINY, labels, root, tmp_path / "a.pt", progress=False)
    assert straight["step"] == 8
    first = train(TINY, labels, root, tmp_path / "b.pt", live_dir=tmp_path / "live", stop_at=4, progress=False)
    assert first["step"] == 4
    assert read_checkpoint(tmp_path / "b.pt")["step"] == 4
    resumed = train(TINY, labels, root, tmp_path / "b.pt", live_dir=tmp_path / "live", progress=False)
    assert resumed["resumed_from"] == 4 and resumed["step"] == 8
    assert resumed["weights_sha256"] == straight["weights_sha256"]
    a, b = read_checkpoint(tmp_path / "a.pt"), read_checkpoint(tmp_path / "b.pt")
    for k in a["model"]:
        assert torch.equal(a["model"][k], b["model"][k]), k
    # Different seed, different weights: the comparison above can fail.
    other = train({**TINY, "seed": 1, "steps": 2}, labels, root, tmp_path / "c.pt", progress=False)
    assert other["weights_sha256"] != straight["weights_sha256"]
    # dvclive curves cover both parts, step by step.
    rows = (tmp_path / "live" / "plots" / "metrics" / "train" / "loss.tsv").read_text().split()
    assert rows[:2] == ["step", "loss"] and [int(s) for s in rows[2::2]] == [2, 4, 6, 8]
    summary = json.loads((tmp_path / "live" / "metrics.json").read_text())
    assert summary["step"] == 8 and np.isfinite(summary["train"]["loss"])
    # A finished run resumes to a no-op.
    again = train(TINY, labels, root, tmp_path / "b.pt", progress=False)
    assert again["step"] == 8 and again["weights_sha256"] == straight["weights_sha256"]
    # A shorter run does not take the longer run's checkpoint for its result.
    shorter = train({**TINY, "steps": 4}, labels, root, tmp_path / "b.pt", progress=False)
    assert shorter["resumed_from"] == 0 and shorter["step"] == 4
    assert shorter["weights_sha256"] != straight["weights_sha256"]


def test_killed_between_checkpoints_resumes_bit_for_bit(renders, tmp_path, monkeypatch):
    """Stopped at step 5 (the last checkpoint at 4, as kill -9 would leave it) and resumed: the
    weights and the checkpoint's bytes are an uninterrupted run's (data order, augmentation and
    dropout come back with the step; no timing is stored)."""
    import drwlc.training.trainer as train_module  # the one loop writes every checkpoint

    labels, root = renders
    cfg = dict(TINY)
    straight = train(cfg, labels, root, tmp_path / "a.pt", progress=False)

    class Killed(Exception):
        pass

    real_save = train_module.save_checkpoint

    def save_or_die(path, state):
        if state["step"] == 5:
            raise Killed
        real_save(path, state)

    monkeypatch.setattr(train_module, "save_checkpoint", save_or_die)
    with pytest.raises(Killed):
        train(cfg, labels, root, tmp_path / "b.pt", stop_at=5, progress=False)
    monkeypatch.setattr(train_module, "save_checkpoint", real_save)
    assert read_checkpoint(tmp_path / "b.pt")["step"] == 4
    resumed = train(cfg, labels, root, tmp_path / "b.pt", progress=False)
    assert resumed["resumed_from"] == 4 and resumed["weights_sha256"] == straight["weights_sha256"]
    assert resumed["loss"] == straight["loss"]
    assert (tmp_path / "b.pt").read_bytes() == (tmp_path / "a.pt").read_bytes()


def test_class_loss_gate_opens_once_and_resumes(renders, tmp_path):
    """learn.loss.pose_feature_grad_gate: the pose gradient into the shared layers stays at
    pose_feature_grad until a logged class-loss mean falls under the gate."""
    labels, root = renders
    held = {**TINY, "loss": {"pose_feature_grad": 0.2, "pose_feature_grad_ramp": 0.0, "pose_feature_grad_gate": 0.0}}
    constant = train(held, labels, root, tmp_path / "held.pt", progress=False)
    # A gate no class loss passes holds the scale all run: the same weights as no gate.
    shut = train({**held, "loss": {**held["loss"], "pose_feature_grad_gate": 1e-9}}, labels, root,
                 tmp_path / "shut.pt", progress=False)
    assert shut["weights_sha256"] == constant["weights_sha256"] and shut["pose_gate_opened_at"] is None
    assert "pose_gate_opened_at" not in constant
    # A gate every loss passes opens after the first logged window (log_every 2), at step 2.
    gated = {**held, "loss": {**held["loss"], "pose_feature_grad_gate": 1e9}}
    straight = train(gated, labels, root, tmp_path / "open.pt", progress=False)
    assert straight["pose_gate_opened_at"] == 2 and straight["weights_sha256"] != constant["weights_sha256"]
    first = train(gated, labels, root, tmp_path / "part.pt", stop_at=4, progress=False)
    assert read_checkpoint(tmp_path / "part.pt")["pose_gate_opened_at"] == 2 and first["step"] == 4
    resumed = train(gated, labels, root, tmp_path / "part.pt", progress=False)
    assert resumed["resumed_from"] == 4 and resumed["weights_sha256"] == straight["weights_sha256"]


def test_nan_loss_raises_and_keeps_checkpoint(renders, tmp_path, monkeypatch):
    labels, root = renders
    ckpt = tmp_path / "m.pt"
    train({**TINY, "steps": 4}, labels, root, ckpt, stop_at=2, progress=False)
    before = ckpt.read_bytes()
    real_forward = criterion_module.SetCriterion.forward
    calls = {"n": 0}

    def poisoned(self, outputs, targets):
        losses = real_forward(self, outputs, targets)
        calls["n"] += 1
        if calls["n"] >= 2:  # the second step after resuming (step 4)
            losses["bbox"] = losses["bbox"] * float("nan")
            losses["loss"] = losses["loss"] + losses["bbox"]
        return losses

    monkeypatch.setattr(criterion_module.SetCriterion, "forward", poisoned)
    with pytest.raises(NonFiniteLossError, match=r"not finite at step 4 \(loss=nan, bbox=nan\)"):
        train({**TINY, "steps": 4, "checkpoint_every": 1}, labels, root, ckpt, progress=False)
    # Step 3 was good and was checkpointed (checkpoint_every 1); step 4 wrote nothing.
    state = read_checkpoint(ckpt)
    assert state["step"] == 3 and ckpt.read_bytes() != before
    assert all(torch.isfinite(v).all() for v in state["model"].values())
    assert not list(tmp_path.glob(".m.pt.*"))  # no temporary file left behind
    assert isinstance(NonFiniteLossError("x"), InputError)


def test_config_is_checked(renders, tmp_path):
    labels, root = renders
    with pytest.raises(InputError, match="learn.model.d_modle is not a known parameter"):
        learn_config({"model": {"d_modle": 64}})
    with pytest.raises(InputError, match="learn.batch_size=0"):
        learn_config({"batch_size": 0})
    with pytest.raises(InputError, match="larger than the 10 training images"):
        train({**TINY, "batch_size": 16}, labels, root, tmp_path / "x.pt", progress=False)
    (tmp_path / "z.pt").write_bytes(b"not a checkpoint")
    with pytest.raises(InputError, match="z.pt: not a readable DETR-DR checkpoint"):
        read_checkpoint(tmp_path / "z.pt")
    assert learn_config({}) == LearnConfig()


def test_checkpoint_of_other_parameters_or_labels_is_not_resumed(renders, tmp_path, capsys):
    labels, root = renders
    ckpt = tmp_path / "y.pt"
    train({**TINY, "steps": 2}, labels, root, ckpt, stop_at=1, progress=False)
    # checkpoint_every does not matter ...
    more = train({**TINY, "steps": 2, "checkpoint_every": 5}, labels, root, ckpt, progress=False)
    assert more["resumed_from"] == 1 and more["step"] == 2
    # ... steps do: the schedule follows them, so a run of other steps is another run.
    longer = train({**TINY, "steps": 3}, labels, root, ckpt, progress=False)
    assert longer["resumed_from"] == 0 and longer["step"] == 3
    assert "learn.steps=2 (now 3); training from scratch" in capsys.readouterr().err
    other = train({**TINY, "steps": 3, "model": {**TINY["model"], "d_model": 32}}, labels, root, ckpt, progress=False)
    assert other["resumed_from"] == 0 and other["step"] == 3
    assert "learn.model.d_model=16 (now 32); training from scratch" in capsys.readouterr().err
    doc = json.loads(labels.read_text())
    doc["annotations"][0]["theta"] += 1.0
    changed = train({**TINY, "steps": 3, "model": {**TINY["model"], "d_model": 32}}, doc, root, ckpt, progress=False)
    assert changed["resumed_from"] == 0
    assert "other training labels" in capsys.readouterr().err
    # Fine-tuning from a checkpoint: its weights, a fresh optimizer and step count.
    tuned = train({**TINY, "steps": 1, "model": {**TINY["model"], "d_model": 32},
                   "loss": {"theta": 0, "phi": 0, "gamma": 0}}, labels, root, tmp_path / "t.pt",
                  init_from=ckpt, progress=False)
    assert tuned["resumed_from"] == 0 and tuned["step"] == 1
    with pytest.raises(InputError, match="does not match learn.model"):
        train({**TINY, "steps": 1}, labels, root, tmp_path / "u.pt", init_from=ckpt, progress=False)


def test_inference_maps_boxes_to_original_pixels(renders, tmp_path):
    labels, root = renders
    ckpt = tmp_path / "m.pt"
    train({**TINY, "steps": 2}, labels, root, ckpt, progress=False)
    model = load_model(ckpt)
    assert model.category_ids == [1] and not model.training
    assert weights_fingerprint(model) == weights_fingerprint(load_model(ckpt))
    rng = np.random.default_rng(0)
    images = [(rng.uniform(size=(48, 48, 3)) * 255).astype(np.uint8),
              (rng.uniform(size=(30, 90, 3)) * 255).astype(np.uint8)]
    results = predict(model, images, score_threshold=0.0, top_k=2, batch_size=1, image_ids=[7, 9])
    assert len(results) == 4
    assert [r["image_id"] for r in results] == [7, 7, 9, 9]
    for r in results:
        w, h = (48, 48) if r["image_id"] == 7 else (90, 30)
        x, y, bw, bh = r["bbox"]
        assert 0 <= x and 0 <= y and x + bw <= w + 1e-6 and y + bh <= h + 1e-6 and bw > 0 and bh > 0
        assert 0 <= r["theta"] < 360 and 0 <= r["phi"] <= 90 and r["gamma"] > 0
        assert r["category_id"] == 1 and 0 <= r["score"] <= 1
    assert predict(model, images, score_threshold=1.01) == []
    # Same box in input pixels, mapped back: a 90 x 30 image letterboxes at scale 32/90, pad y 32*(1-30/90)/2.
    from drwlc.detr.inference import image_results
    out = image_results(1, (30, 90), (32 / 90, 0.0, 32 * (1 - 30 / 90) / 2), torch.tensor([0.9]),
                        torch.tensor([0]), torch.tensor([[8.0, 12.0, 16.0, 18.0]]),
                        torch.tensor([[1.0, 2.0, 3.0]]), [1], 0.5, 1)
    assert out[0]["bbox"] == pytest.approx([22.5, 3.75, 22.5, 16.875])
    with pytest.raises(InputError, match="image 0 has shape"):
        predict(model, [np.zeros((8, 8), np.uint8)])


def test_command_line_and_launch(renders, tmp_path, capsys):
    import yaml

    from drwlc.detr.train import launch, main

    labels, root = renders
    params = tmp_path / "params.yaml"
    params.write_text(yaml.safe_dump({"learn": {**TINY, "steps": 2}}))
    args = ["--labels", str(labels), "--root", str(root), "--checkpoint", str(tmp_path / "cli.pt"), "--no-progress"]
    main(["--config", str(params), "--section", "learn", *args])
    assert read_checkpoint(tmp_path / "cli.pt")["step"] == 2
    params.write_text(yaml.safe_dump({"learn": {**TINY, "lr": "fast"}}))
    with pytest.raises(SystemExit) as exit_info:
        main(["--config", str(params), "--section", "learn", *args])
    assert exit_info.value.code == 2
    assert capsys.readouterr().err.strip().splitlines()[-1].startswith("error: params.yaml: learn.lr='fast'")
    summary = launch({**TINY, "steps": 2, "nproc": 1}, labels, root, tmp_path / "l.pt", progress=False)
    assert summary["step"] == 2
