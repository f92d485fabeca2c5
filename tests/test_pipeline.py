"""End to end: the real `dvc repro` on a tiny configuration in a temporary copy of the repo.

One repo serves every test here, the forced reruns of the trained stages last: a second tiny repo
for them cost the suite a whole `dvc repro` (68 worker-seconds) to save half a minute of one worker."""

import json

import pytest
import yaml
from tiny_pipeline import dvc, tiny_repo

from drwlc.core.machine import cores

TRAINED = (("nerf_fit", "live"), ("learn", "live"), ("check", "live"), ("crop_pose", "train"))
FORKED = tuple((stage, None) for stage in ("testsets", "watch", "label_boxes", "detect", "refine"))  # fork `workers`


@pytest.fixture(scope="module")
def repo(tmp_path_factory):
    return tiny_repo(tmp_path_factory.mktemp("repo"))


def test_repro_runs_every_stage_and_writes_the_metrics(repo):
    for out in ("data/nerf/tree.pt", "data/labels/labels.json", "data/learn/model.pt", "data/check/model.pt",
                "data/crop_pose/model.pt", "data/paper_set/annotations.json", "data/detections/check/clean.json",
                "data/refined/refined/clean.json", "data/refined/crop/clean.json", "reports/tables.md",
                "reports/evaluate/scenes.png"):
        assert (repo / out).is_file(), out
    headline = json.dumps(json.loads(dvc(repo, "metrics", "show", "--json")))  # the declared metrics
    for name in ("headline/clean.json", "headline/paper.json", "check", "learn", "refined", "mAP", "theta", "gamma"):
        assert f'{name}"' in headline, name
    detail = json.dumps(json.loads(dvc(repo, "metrics", "show", "--json", "reports/evaluate/metrics.json",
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


def test_second_repro_runs_nothing(repo):
    assert list((repo / "drwlc").rglob("*.pyc")), "the stages ran the copy's code"
    assert "up to date" in dvc(repo, "status")  # bytecode is not a dependency
    out = dvc(repo, "repro")
    assert "Running stage" not in out


def _stale_after(repo, section: str, key: str, value) -> set[str]:
    """The stages `dvc status` calls changed once params.yaml's `section.key` is `value`, and every
    stage after them (`drwlc repro`'s `stale_stages`): those a `dvc repro` would run. The params
    are put back."""
    from drwlc.cli.repro import parse_dot

    before = (repo / "params.yaml").read_text()
    params = yaml.safe_load(before)
    params[section][key] = value
    (repo / "params.yaml").write_text(yaml.safe_dump(params, sort_keys=False))
    try:
        changed = set(json.loads(dvc(repo, "status", "--json")))
    finally:
        (repo / "params.yaml").write_text(before)
    g = parse_dot(dvc(repo, "dag", "--dot"))
    return g.reach(changed, g.after)


def test_a_refinement_or_scoring_knob_detects_nothing_again(repo):
    # Detections and refinements are cached outputs of their own: a refine knob re-runs
    # refinement and the scores, a scoring knob the scores alone, neither the detection.
    assert _stale_after(repo, "refine", "template_starts", 2) == {"refine", "evaluate"}
    assert _stale_after(repo, "evaluate", "bootstrap", 50) == {"evaluate"}
    assert _stale_after(repo, "evaluate", "detection", {**yaml.safe_load((repo / "params.yaml").read_text())[
        "evaluate"]["detection"], "min_object_px": 30.0}) == {"detect", "refine", "evaluate"}
    assert "up to date" in dvc(repo, "status")


def test_a_test_set_change_and_refinement_off_rerun_only_what_reads_them(repo):
    # One repro for two changes (evaluate runs once): a test set's count reruns testsets and
    # the evaluation's stages but the paper set, nothing trained. Table 1 and 2 run evaluate with
    # refinement off; a declared figure it did not write failed every such experiment at its last step.
    params = yaml.safe_load((repo / "params.yaml").read_text())
    params["testsets"]["clean_count"] = 5
    params["evaluate"]["refine_model"] = None
    (repo / "params.yaml").write_text(yaml.safe_dump(params, sort_keys=False))
    (repo / "reports/evaluate/refine.png").unlink()
    out = dvc(repo, "repro")
    ran = sorted(line.split("'")[1] for line in out.splitlines() if line.startswith("Running stage"))
    assert ran == ["detect", "evaluate", "refine", "testsets"]
    assert (repo / "reports/evaluate/refine.png").stat().st_size > 0
    metrics = json.loads((repo / "reports/evaluate/metrics.json").read_text())
    assert "refined" not in metrics and "check" in metrics
    assert len(json.loads((repo / "data/test/clean/annotations.json").read_text())["images"]) == 5


def _artifact_hashes(repo) -> dict:
    """{stage: {out path: md5}} of the cached outputs (data/) in dvc.lock; metrics and plots,
    which hold timings, are left out."""
    lock = yaml.safe_load((repo / "dvc.lock").read_text())["stages"]
    return {name: {o["path"]: o.get("md5") for o in stage.get("outs", []) if o["path"].startswith("data/")}
            for name, stage in lock.items()}


def test_forced_rerun_at_other_machine_settings_writes_the_same_bytes(repo):
    # `dvc repro -f -s <stage>` after a finished run: no resume cache is left to skip the
    # training, every declared output (curves included) is written, and the artifacts are
    # byte-identical, so nothing downstream is out of date. The first run had the machine's
    # workers and prefetch; this one one worker and the other prefetch (drwlc/core/machine.py):
    # machine settings change no output byte. Last in this file: the tests above change only
    # the test sets' and evaluate's params, which no trained stage reads.
    before = _artifact_hashes(repo)
    for stage, _ in TRAINED:
        assert not (repo / ".cache" / stage).exists(), stage
    machine = {"DRWLC_WORKERS": "1", "DRWLC_PREFETCH": "on" if cores() < 2 else "off"}
    out = dvc(repo, "repro", "-f", "-s", *(stage for stage, _ in TRAINED + FORKED), env=machine)
    for stage, curves in TRAINED + FORKED:
        assert f"Running stage '{stage}'" in out
        curve = repo / "reports" / stage / str(curves) / "plots" / "metrics" / "train" / "loss.tsv"
        assert curves is None or curve.is_file()
    assert _artifact_hashes(repo) == before
    # Only the times may differ, which evaluate reports: nothing else is out of date.
    stale = json.loads(dvc(repo, "status", "--json"))
    assert set(stale) <= {"evaluate"}
    changed = {k: v for entry in stale.get("evaluate", []) for k, v in entry.get("changed deps", {}).items()}
    assert set(changed) <= {"reports/detect/times.json", "reports/refine/times.json"}, stale
