"""End to end: a trained stage forced to run again trains to the same bytes (the real `dvc repro -f`).

On a tiny repo of its own, repro'd up to the trained stages (evaluate, which reads them all, is
tests/test_pipeline.py's), so it runs on the other `make test` worker beside that file."""

import pytest
import yaml
from tiny_pipeline import dvc, tiny_repo

TRAINED = (("nerf_fit", "live"), ("learn", "live"), ("check", "live"), ("crop_pose", "train"))


@pytest.fixture(scope="module")
def repo(tmp_path_factory):
    return tiny_repo(tmp_path_factory.mktemp("rerun_repo"), targets=("check", "crop_pose"))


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
    for stage, curves in TRAINED:
        assert not (repo / ".cache" / stage).exists(), stage
        out = dvc(repo, "repro", "-f", "-s", stage)
        assert f"Running stage '{stage}'" in out
        assert (repo / "reports" / stage / curves / "plots" / "metrics" / "train" / "loss.tsv").is_file()
    assert _artifact_hashes(repo) == before
    assert "up to date" in dvc(repo, "status", "check", "crop_pose")
