"""A fabricated ``dvc exp show --json`` payload for the benchmarks' tests (tests/test_tables.py,
tests/test_objects_benchmark.py), in the layout DVC 3.67 writes: the workspace and a baseline
commit, its experiments under ``experiments[].revs[]`` with ``data.params``, ``data.metrics`` and
the queue's ``executor.state``."""

from __future__ import annotations

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # the benchmarks package

from benchmarks import experiments as ex  # noqa: E402


def params_of(overrides: list[str]) -> dict:
    """params.yaml's data after `-S` overrides (only the keys set)."""
    doc: dict = {}
    for text in overrides:
        path, value = ex.parse_override(text)
        node = doc
        for key in path[:-1]:
            node = node.setdefault(key, {})
        node[path[-1]] = value
    return doc


def rev(name: str, params: dict, metrics: dict, timestamp: str, error=None) -> dict:
    return {"rev": f"{abs(hash((name, timestamp))):040x}"[:40], "name": name,
            "data": {"rev": "x", "timestamp": timestamp, "params": {"params.yaml": {"data": params}},
                     "metrics": {f: {"data": d} for f, d in metrics.items()}, "deps": {}, "outs": {}, "meta": {}},
            "error": error, "experiments": None}


def group(revision: dict, state: str | None) -> dict:
    executor = None if state is None else {"state": state, "name": "dvc-task", "local": {
        "root": None, "log": None, "pid": None, "returncode": 0 if state == "success" else None, "task_id": "t"}}
    return {"revs": [revision], "executor": executor, "name": revision["name"]}


def payload(groups: list[dict], baseline_metrics: dict) -> list:
    """The workspace and one baseline commit holding `groups`."""
    base = rev("main", {"learn": {"seed": 0}}, baseline_metrics, "2026-12-14T10:00:00")
    return [{"rev": "workspace", "name": None, "data": {**base["data"], "timestamp": None}, "error": None,
             "experiments": None},
            {**base, "rev": "b" * 40, "experiments": groups}]


def evaluate_metrics(values: dict) -> dict:
    """{model: {set: {metric: value}}} from {(model, set, metric): value}."""
    out: dict = {}
    for (model, set_name, metric), v in values.items():
        out.setdefault(model, {}).setdefault(set_name, {})[metric] = v
    return out
