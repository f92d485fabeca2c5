"""The benchmarks read the metrics files dvc.yaml no longer declares (all but evaluate's headline)
from each experiment's commit: `dvc exp show --json` shows the headline, git the rest."""

from __future__ import annotations

import json
import subprocess

from exp_show_payload import evaluate_metrics, group, params_of, payload, rev  # puts the repository on sys.path

from benchmarks import experiments as ex


def test_undeclared_metrics_files_are_read_from_the_experiments_commit():
    headline = {"reports/evaluate/headline/clean.json": {"check": {"mAP": 0.8}}}
    r = rev("exp-a", params_of(["learn.seed=0"]), headline, "2026-12-16T10:00:00")
    committed = {"reports/evaluate/metrics.json": evaluate_metrics({("check", "clean", "map"): 0.8}),
                 "reports/learn/metrics.json": {"steps": 1500}}
    asked = []

    def read_file(revision, path):
        asked.append(revision)
        return committed.get(path)

    (exp,) = ex.experiments(payload([group(r, "success")], {}), read_file=read_file)
    assert exp.metric("evaluate", "check", "clean", "map") == 0.8
    assert exp.metric("learn", "steps") == 1500 and exp.metric("check", "steps") is None
    assert set(asked) == {r["rev"]} and exp.finished


def test_committed_json_reads_a_file_of_a_commit(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "m.json").write_text(json.dumps({"a": 1}))
    for args in (["init", "-q"], ["add", "m.json"],
                 ["-c", "user.name=t", "-c", "user.email=t@t", "commit", "-qm", "m"]):
        subprocess.run(["git", *args], check=True, capture_output=True)
    head = subprocess.run(["git", "rev-parse", "HEAD"], capture_output=True, text=True, check=True).stdout.strip()
    assert ex.committed_json(head, "m.json") == {"a": 1}
    assert ex.committed_json(head, "missing.json") is None
