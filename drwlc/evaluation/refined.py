"""The refine stage's output: the refined model's refinements and crop poses of every set's subset.

Under its root: ``refined/<set>.json``, the refined COCO results of the set's first
``subset`` images (`drwlc.refine.Refined.as_result`'s fields on each); ``crop/<set>.json``, the
same detections with the crop pose model's pose before refinement
(`drwlc.evaluation.refine_sets.crop_results`; none without a crop pose model); ``refine.json``,
{model: the model refined or null, subset: images a set (0: all), template_hypotheses: whether
the results carry the template match's, sets: {set: the refinement's stats, times included}}.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

from drwlc.core.io import atomic_write_text, read_json, write_json

SUMMARY = "refine.json"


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


def write_refinements(root, done: Refinements) -> None:
    root = Path(root)
    for kind, by_set in (("refined", done.refined), ("crop", done.crop)):
        (root / kind).mkdir(parents=True, exist_ok=True)
        for name, results in by_set.items():
            atomic_write_text(root / kind / f"{name}.json", json.dumps(results))
    write_json(root / SUMMARY, {"model": done.model, "subset": done.subset,
                                "template_hypotheses": done.template_hypotheses, "sets": done.stats})


def read_refinements(root) -> Refinements:
    """The refine stage's output under `root`; InputError where a file is missing."""
    root = Path(root)
    summary = read_json(root / SUMMARY, "refinement summary", "run the refine stage")
    done = Refinements(summary["model"], int(summary["subset"]), bool(summary["template_hypotheses"]),
                       stats=summary["sets"])
    for name in done.stats:
        done.refined[name] = read_json(root / "refined" / f"{name}.json", "refined results", "run the refine stage")
        path = root / "crop" / f"{name}.json"
        if path.is_file():
            done.crop[name] = read_json(path, "crop poses")
    return done
