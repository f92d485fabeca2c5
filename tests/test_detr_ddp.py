"""Two processes under torchrun (gloo, CPU) end with identical weights."""

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest
import torch

from drwlc.detr.checkpoint import read_model_checkpoint as read_checkpoint
from drwlc.detr.synthetic import write_synthetic_renders

REPO = Path(__file__).resolve().parents[1]

SCRIPT = """
import json, os, sys
from drwlc.detr.train import train
cfg, labels, root, ckpt, out = json.loads(sys.argv[1]), *sys.argv[2:6]
summary = train(cfg, labels, root, ckpt, live_dir=os.path.join(out, "live"), progress=False)
with open(os.path.join(out, f"rank{os.environ['RANK']}.json"), "w") as f:
    json.dump({**summary, "world": int(os.environ["WORLD_SIZE"])}, f)
"""

CONFIG = {
    "model": {"input_size": 32, "channels": [8, 8, 16, 16], "d_model": 16, "nhead": 2, "enc_layers": 1,
              "dec_layers": 1, "ffn_dim": 32, "num_queries": 3, "dropout": 0.1},
    "batch_size": 4, "steps": 4, "warmup_steps": 1, "checkpoint_every": 2, "log_every": 1, "lr": 1e-3,
    "device": "cpu",
}


def test_two_process_run_keeps_ranks_identical(tmp_path):
    labels = write_synthetic_renders(tmp_path / "renders", 8, size=32, seed=2)
    script = tmp_path / "ddp_train.py"
    script.write_text(SCRIPT)
    env = {**os.environ, "PYTHONPATH": str(REPO), "OMP_NUM_THREADS": "1"}
    cmd = [sys.executable, "-m", "torch.distributed.run", "--standalone", "--nproc_per_node", "2",
           str(script), json.dumps(CONFIG), str(labels), str(tmp_path / "renders"), str(tmp_path / "m.pt"),
           str(tmp_path)]
    proc = subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=180, cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr[-3000:]
    ranks = [json.loads((tmp_path / f"rank{r}.json").read_text()) for r in (0, 1)]
    assert [r["world"] for r in ranks] == [2, 2]
    assert ranks[0]["step"] == ranks[1]["step"] == 4
    assert ranks[0]["weights_sha256"] == ranks[1]["weights_sha256"]
    # Both saw the same, process-averaged losses; rank 0 wrote the checkpoint and the logs.
    assert ranks[0]["loss"] == pytest.approx(ranks[1]["loss"])
    state = read_checkpoint(tmp_path / "m.pt")
    assert state["step"] == 4
    from drwlc.detr.inference import load_model
    from drwlc.training.checkpoint import weights_fingerprint
    assert weights_fingerprint(load_model(tmp_path / "m.pt")) == ranks[0]["weights_sha256"]
    assert (tmp_path / "live" / "metrics.json").is_file()
    assert torch.isfinite(torch.tensor(ranks[0]["loss"]))


def test_launch_on_two_processes_returns_the_first_processes_summary(tmp_path, monkeypatch):
    # The learn stage's path (learn.nproc 2): its metrics.json takes the loss terms from this summary.
    from drwlc.detr.train import launch
    from drwlc.training.checkpoint import weights_fingerprint

    labels = write_synthetic_renders(tmp_path / "renders", 8, size=32, seed=2)
    monkeypatch.setenv("OMP_NUM_THREADS", "1")
    summary = launch({**CONFIG, "nproc": 2}, labels, tmp_path / "renders", tmp_path / "m.pt", progress=False)
    assert summary["step"] == 4 and torch.isfinite(torch.tensor(summary["loss"])) and "giou" in summary
    from drwlc.detr.inference import load_model
    assert summary["weights_sha256"] == weights_fingerprint(load_model(tmp_path / "m.pt"))
