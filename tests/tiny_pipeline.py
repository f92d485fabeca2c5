"""The tiny pipeline the end-to-end tests share: a git copy of the repository at tiny params, `dvc repro` in it."""

import os
import shutil
import subprocess
import sys
from pathlib import Path

import yaml

ROOT = Path(__file__).resolve().parents[1]
# Tiny values for every stage so the whole pipeline runs in the suite's budget.
TINY = {
    "capture": {"size": 32, "heldout_views": 2},
    "backgrounds": {"count": 4, "size": 32},
    "testsets": {"clean_count": 4, "scenes_count": 3, "shadows_count": 3, "photos_count": 4, "rooms_heldout_count": 4,
                 "size": 32, "photos_scales_count": 3},  # photos_scales: 640x480 at any size
    "nerf_fit": {"steps": 30, "batch_rays": 512, "grid_levels": [8, 16], "hidden": 16, "coarse_res": 16,
                 "checkpoint_every": 10, "occupancy_interval": 5, "report_batch": 2, "figure_count": 1},
    "watch": {"theta_step": 90, "phi_step": 90, "size": 32},
    "label_boxes": {"figure_count": 2},
    "learn": {"steps": 3, "batch_size": 4, "checkpoint_every": 2, "log_every": 1, "warmup_steps": 1, "nproc": 1,
              "model": {"input_size": 32, "channels": [8, 8, 16, 16], "d_model": 16, "nhead": 2, "ffn_dim": 32,
                        "num_queries": 3, "enc_layers": 1, "dec_layers": 1}},
    "check": {"steps": 2, "R": 8, "pool_size": 4, "render_batch": 4, "pose_batch": 2, "composite_batch": 2,
              "log_every": 1, "warmup_steps": 1},
    "crop_pose": {"size": 16, "channels": [4, 8], "views": 16, "render_batch": 16, "steps": 2, "batch_size": 2,
                  "heldout": 2, "log_every": 1, "warmup_steps": 1},
    "evaluate": {"paper_count": 4, "figure_count": 2, "bootstrap": 100, "detection": {"batch_size": 4}},
}


def update(base: dict, values: dict) -> None:
    for key, value in values.items():
        if isinstance(value, dict):
            update(base[key], value)
        else:
            base[key] = value


def tracked_files() -> list[str]:
    out = subprocess.run(["git", "ls-files", "-co", "--exclude-standard"], cwd=ROOT,
                         capture_output=True, text=True, check=True).stdout
    return [f for f in out.splitlines() if f and (ROOT / f).is_file()]


def run(args, cwd, env: dict | None = None):
    # The copy's own code runs (PYTHONPATH), so its bytecode lands beside the copy's deps, as in a
    # user's checkout: `dvc status` must stay clean all the same.
    full = dict(os.environ, PATH=f"{Path(sys.executable).parent}{os.pathsep}{os.environ['PATH']}",
                DVC_NO_ANALYTICS="1", PYTHONPATH=str(cwd), **(env or {}))
    full.pop("PYTHONDONTWRITEBYTECODE", None)  # write bytecode, as most Pythons do
    return subprocess.run(args, cwd=cwd, capture_output=True, text=True, env=full)


def dvc(cwd, *args, env: dict | None = None):
    proc = run([sys.executable, "-m", "dvc", *args], cwd, env)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    return proc.stdout


def tiny_repo(dst: Path, overrides: dict | None = None, prepare=None, targets: tuple = ()) -> Path:
    """A git copy of the repository's tracked files (no dvc.lock) at the TINY params (and
    `overrides`), `prepare(dst)` run on it before the commit, after a `dvc repro` (of `targets`
    and what they need, when given)."""
    for f in tracked_files():
        if f == "dvc.lock":
            continue
        (dst / f).parent.mkdir(parents=True, exist_ok=True)
        shutil.copy2(ROOT / f, dst / f)
    if prepare is not None:
        prepare(dst)
    params = yaml.safe_load((dst / "params.yaml").read_text())
    update(params, TINY)
    update(params, overrides or {})
    (dst / "params.yaml").write_text(yaml.safe_dump(params, sort_keys=False))
    for args in (["init", "-q"], ["add", "-A"], ["-c", "user.name=t", "-c", "user.email=t@t", "commit", "-qm", "tiny"]):
        subprocess.run(["git", *args], cwd=dst, check=True, capture_output=True)
    dvc(dst, "repro", *targets)
    return dst


