"""The refine stage's output: the refined model's refinements and crop poses of every set's subset.

Under its root: ``refined/<set>.json``, the refined COCO results of the set's first
``subset`` images (`drwlc.refine.Refined.as_result`'s fields on each); ``crop/<set>.json``, the
same detections with the crop pose model's pose before refinement
(`drwlc.evaluation.refine_sets.crop_results`; none without a crop pose model); ``refine.json``,
{model: the model refined or null, subset: images a set (0: all), template_hypotheses: whether
the results carry the template match's, sets: {set: the refinement's stats}}. The times (each
result's ``refine_seconds``, a set's ``refine_ms_per_detection``) go to a report of their own,
so a re-run refinement with the same results leaves its output's bytes, and evaluate, as they were.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

from drwlc.core.io import atomic_dir, read_json, write_json

SUMMARY = "refine.json"
TIMED = ("refine_ms_per_detection",)  # the stats that are times


@dataclass
class Refinements:
    """What the refine stage made: `model` refined (None: refinement off) on each set's first
    `subset` images; {set: results} refined and with the crop pose (`crop`, empty without a
    crop pose model), {set: stats}."""

    model: str | None = None
    subset: int = 0
    template_hypotheses: bool = False
    refined: dict = field(default_factory=dict)
    crop: dict = field(default_factory=dict)
    stats: dict = field(default_factory=dict)


def write_refinements(root, times, done: Refinements) -> None:
    """`done` under `root`, its times to the report `times` ({set: {refine_ms_per_detection}})."""
    with atomic_dir(root) as tmp:  # a failed run leaves no half-written folder
        for kind, by_set in (("refined", done.refined), ("crop", done.crop)):
            (tmp / kind).mkdir(parents=True, exist_ok=True)
            for name, results in by_set.items():
                untimed = [{k: v for k, v in r.items() if k != "refine_seconds"} for r in results]
                (tmp / kind / f"{name}.json").write_text(json.dumps(untimed))
        stats = {name: {k: v for k, v in s.items() if k not in TIMED} for name, s in done.stats.items()}
        write_json(tmp / SUMMARY, {"model": done.model, "subset": done.subset,
                                   "template_hypotheses": done.template_hypotheses, "sets": stats})
    write_json(times, {name: {k: s[k] for k in TIMED if k in s} for name, s in done.stats.items()})


def read_refinements(root, times) -> Refinements:
    """The refine stage's output under `root`, the times of the report `times` among its stats;
    InputError where a file is missing."""
    root = Path(root)
    summary = read_json(root / SUMMARY, "refinement summary", "run the refine stage")
    took = read_json(times, "refinement times", "run the refine stage")
    done = Refinements(summary["model"], int(summary["subset"]), bool(summary["template_hypotheses"]),
                       stats={name: {**s, **took.get(name, {})} for name, s in summary["sets"].items()})
    for name in done.stats:
        done.refined[name] = read_json(root / "refined" / f"{name}.json", "refined results", "run the refine stage")
        path = root / "crop" / f"{name}.json"
        if path.is_file():
            done.crop[name] = read_json(path, "crop poses")
    return done
