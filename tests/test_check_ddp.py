"""Checking under torchrun: two processes (gloo, CPU) render their own views and end with identical weights."""

import json
import os
import subprocess
import sys
from pathlib import Path

from test_check_train import learn_model  # noqa: F401  (the fixture: a tiny learn checkpoint)

REPO = Path(__file__).resolve().parents[1]

SCRIPT = """
import json, os, sys
sys.path.insert(0, sys.argv[3])
import torch
from test_check_train import FOV, RADIUS, SIZE, backgrounds, small_config, toy_tree_renderer
from drwlc.check.train import train_check
summary = train_check(small_config(), sys.argv[1], toy_tree_renderer(), backgrounds(), sys.argv[2], SIZE, FOV,
                      RADIUS, progress=False)
with open(os.path.join(os.path.dirname(sys.argv[2]), f"rank{os.environ['RANK']}.json"), "w") as f:
    json.dump({k: summary[k] for k in ("step", "weights_sha256", "rendered_views")}, f)
"""


def test_two_process_check_keeps_ranks_identical(learn_model, tmp_path):  # noqa: F811
    script = tmp_path / "ddp_check.py"
    script.write_text(SCRIPT)
    env = {**os.environ, "PYTHONPATH": str(REPO), "OMP_NUM_THREADS": "1"}
    out = tmp_path / "check.pt"
    cmd = [sys.executable, "-m", "torch.distributed.run", "--standalone", "--nproc_per_node", "2",
           str(script), str(learn_model), str(out), str(REPO / "tests")]
    proc = subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=240, cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr[-3000:]
    ranks = [json.loads((tmp_path / f"rank{r}.json").read_text()) for r in (0, 1)]
    assert ranks[0]["step"] == ranks[1]["step"] == 4
    # Each rank draws and renders its own viewpoints and composites (seeded by rank), so only
    # the gradients DDP averages keep the two copies of the model equal.
    assert ranks[0]["weights_sha256"] == ranks[1]["weights_sha256"]
    from drwlc.detr.inference import load_model
    from drwlc.training.checkpoint import weights_fingerprint
    assert weights_fingerprint(load_model(out)) == ranks[0]["weights_sha256"]
