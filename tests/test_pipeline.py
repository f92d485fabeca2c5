"""End to end: the real `dvc repro` on a tiny configuration in a temporary copy of the repo."""

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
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
    "evaluate": {"paper_count": 4, "figure_count": 2, "detection": {"batch_size": 4}},
}


def _update(base: dict, values: dict) -> None:
    for key, value in values.items():
        if isinstance(value, dict):
            _update(base[key], value)
        else:
            base[key] = value


def _tracked_files() -> list[str]:
    out = subprocess.run(["git", "ls-files", "-co", "--exclude-standard"], cwd=ROOT,
                         capture_output=True, text=True, check=True).stdout
    return [f for f in out.splitlines() if f and (ROOT / f).is_file()]


def _run(args, cwd):
    # The copy's own code runs (PYTHONPATH), so its bytecode lands beside the copy's deps, as in a
    # user's checkout: `dvc status` must stay clean all the same.
    env = dict(os.environ, PATH=f"{Path(sys.executable).parent}{os.pathsep}{os.environ['PATH']}",
               DVC_NO_ANALYTICS="1", PYTHONPATH=str(cwd))
    env.pop("PYTHONDONTWRITEBYTECODE", None)  # write bytecode, as most Pythons do
    return subprocess.run(args, cwd=cwd, capture_output=True, text=True, env=env)


def _dvc(cwd, *args):
    proc = _run([sys.executable, "-m", "dvc", *args], cwd)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    return proc.stdout


def tiny_repo(dst: Path, overrides: dict | None = None, prepare=None) -> Path:
    """A git copy of the repository's tracked files (no dvc.lock) at the TINY params (and
    `overrides`), `prepare(dst)` run on it before the commit, after a `dvc repro`."""
    for f in _tracked_files():
        if f == "dvc.lock":
            continue
        (dst / f).parent.mkdir(parents=True, exist_ok=True)
        shutil.copy2(ROOT / f, dst / f)
    if prepare is not None:
        prepare(dst)
    params = yaml.safe_load((dst / "params.yaml").read_text())
    _update(params, TINY)
    _update(params, overrides or {})
    (dst / "params.yaml").write_text(yaml.safe_dump(params, sort_keys=False))
    for args in (["init", "-q"], ["add", "-A"], ["-c", "user.name=t", "-c", "user.email=t@t", "commit", "-qm", "tiny"]):
        subprocess.run(["git", *args], cwd=dst, check=True, capture_output=True)
    _dvc(dst, "repro")
    return dst


@pytest.fixture(scope="module")
def repo(tmp_path_factory):
    return tiny_repo(tmp_path_factory.mktemp("repo"))


def test_repro_runs_every_stage_and_writes_the_metrics(repo):
    for out in ("data/nerf/tree.pt", "data/labels/labels.json", "data/learn/model.pt", "data/check/model.pt",
                "data/crop_pose/model.pt", "reports/tables.md", "reports/evaluate/scenes.png"):
        assert (repo / out).is_file(), out
    headline = json.dumps(json.loads(_dvc(repo, "metrics", "show", "--json")))  # the declared metrics
    for name in ("headline/clean.json", "headline/paper.json", "check", "learn", "refined", "mAP", "theta", "gamma"):
        assert f'{name}"' in headline, name
    detail = json.dumps(json.loads(_dvc(repo, "metrics", "show", "--json", "reports/evaluate/metrics.json",
                                        "reports/nerf_fit/metrics.json", "reports/label_boxes/metrics.json")))
    for name in ("check", "learn", "crop", "clean", "scenes", "paper", "ap50", "theta_mean_deg", "psnr",
                 "box_iou_mean"):
        assert f'"{name}"' in detail, name


def test_repro_produces_the_capture_backgrounds_and_test_sets(repo):
    assert len(list((repo / "data/rig/images").glob("*.png"))) == 52
    assert (repo / "data/rig/transforms.json").is_file()
    assert len(list((repo / "data/backgrounds").glob("*.png"))) == 4
    assert (repo / "data/test/clean/annotations.json").is_file()
    assert (repo / "data/test/scenes/annotations.json").is_file()
    assert (repo / "reports/capture/contact_sheet.png").is_file()


def test_dvc_never_reaches_the_network(repo):
    config = (repo / ".dvc/config").read_text()
    assert "analytics = false" in config and "check_update = false" in config


def test_second_repro_runs_nothing_and_a_test_set_change_reruns_only_what_reads_it(repo):
    assert list((repo / "drwlc").rglob("*.pyc")), "the stages ran the copy's code"
    assert "up to date" in _dvc(repo, "status")  # bytecode is not a dependency
    out = _dvc(repo, "repro")
    assert "Running stage" not in out
    params = yaml.safe_load((repo / "params.yaml").read_text())
    params["testsets"]["clean_count"] = 5
    (repo / "params.yaml").write_text(yaml.safe_dump(params, sort_keys=False))
    out = _dvc(repo, "repro")
    ran = sorted(line.split("'")[1] for line in out.splitlines() if line.startswith("Running stage"))
    assert ran == ["evaluate", "testsets"]


def _artifact_hashes(repo) -> dict:
    """{stage: {out path: md5}} of the cached outputs (data/) in dvc.lock; metrics and plots,
    which hold timings, are left out."""
    lock = yaml.safe_load((repo / "dvc.lock").read_text())["stages"]
    return {name: {o["path"]: o.get("md5") for o in stage.get("outs", []) if o["path"].startswith("data/")}
            for name, stage in lock.items()}


def test_forced_rerun_of_each_trained_stage_trains_again_to_the_same_bytes(repo):
    # `dvc repro -f -s <stage>` after a finished run: no resume cache is left to skip the
    # training, every declared output (curves included) is written, and the artifacts are
    # byte-identical, so nothing downstream is out of date.
    before = _artifact_hashes(repo)
    for stage, curves in (("nerf_fit", "live"), ("learn", "live"), ("check", "live"), ("crop_pose", "train")):
        assert not (repo / ".cache" / stage).exists(), stage
        out = _dvc(repo, "repro", "-f", "-s", stage)
        assert f"Running stage '{stage}'" in out
        assert (repo / "reports" / stage / curves / "plots" / "metrics" / "train" / "loss.tsv").is_file()
    assert _artifact_hashes(repo) == before
    assert "up to date" in _dvc(repo, "status")


def test_evaluate_without_refinement_writes_every_declared_output(repo):
    # Table 1 and 2 run evaluate with refinement off; a declared figure it did not write failed
    # every such experiment at its last step.
    params = yaml.safe_load((repo / "params.yaml").read_text())
    params["evaluate"]["refine_model"] = None
    (repo / "params.yaml").write_text(yaml.safe_dump(params, sort_keys=False))
    (repo / "reports/evaluate/refine.png").unlink()
    out = _dvc(repo, "repro")
    ran = sorted(line.split("'")[1] for line in out.splitlines() if line.startswith("Running stage"))
    assert ran == ["evaluate"] and (repo / "reports/evaluate/refine.png").stat().st_size > 0
    metrics = json.loads((repo / "reports/evaluate/metrics.json").read_text())
    assert "refined" not in metrics and "check" in metrics
