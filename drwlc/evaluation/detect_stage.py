"""The detect stage: every model on every evaluation set, at each image's own resolution.

Each model of ``--models`` detects every set of `evaluate.sets` (the paper protocol's from the
paper_set stage, the test sets, your own under `evaluate.extra_sets`) with `evaluate.detection`,
`evaluate.score_threshold` and `evaluate.top_k`; the results (and apart, their times) are written as
`drwlc.evaluation.detections` lays them out, for the refine and evaluate stages.
"""

from __future__ import annotations

from drwlc.core.machine import STAGE_THREADS, Machine
from drwlc.evaluation.config import EvaluateConfig
from drwlc.evaluation.detect import detect_all
from drwlc.evaluation.detections import write_detections
from drwlc.evaluation.models import load_models
from drwlc.evaluation.sets import load_sets


def run_detect(cfg: EvaluateConfig, machine: Machine, models: dict, test, paper, extra, out, times) -> dict:
    """The stage: each model of `models` ({name: checkpoint}) on the sets of `test`, `paper` and
    `extra`, written to `out` (the seconds each took to `times`); {(model, set): (results, seconds)}."""
    import torch

    loaded = load_models(models)
    torch.set_num_threads(STAGE_THREADS)
    found = detect_all(loaded, load_sets(cfg, test, paper, extra), cfg, machine.workers)
    write_detections(out, times, found)
    return found
