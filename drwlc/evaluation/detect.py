"""Detection of the evaluation sets: each model on each set, on every core.

Every model's detection of every set is one work item of a pool of forked workers
(`drwlc.core.forked`) handed out costliest first (taken a set at a time and a model at a time,
the second core idled through the detections). The results are those of one process (every item
is independent, the workers on one torch thread as the stages themselves,
`drwlc.core.machine.STAGE_THREADS`); only the measured times differ.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

from tqdm.auto import tqdm

from drwlc.core.forked import forked_map
from drwlc.detr.multiscale import MultiScaleConfig, detect_images
from drwlc.evaluation.config import EvaluateConfig
from drwlc.evaluation.sets import EvalSet, set_pixels


def detect_set(model, eval_set: EvalSet, score_threshold: float, top_k: int,
               detection: MultiScaleConfig = MultiScaleConfig()) -> tuple[list[dict], float]:
    """(results, seconds) of one model on one set, detected at each image's own resolution
    (`detection`), the set's image ids on the results."""
    ids = [int(im["id"]) for im in eval_set.labels["images"]]
    start = time.perf_counter()
    results = detect_images(model, eval_set.images, detection, score_threshold, top_k, ids)
    return results, time.perf_counter() - start


def model_set_tasks(models, eval_sets: list[EvalSet]) -> tuple[list[tuple[str, int]], list[float]]:
    """(model, set index) of each model on each set, and its cost (the set's pixels)."""
    tasks = [(m, i) for m in models for i in range(len(eval_sets))]
    return tasks, [set_pixels(eval_sets[i]) for _, i in tasks]


@dataclass
class Detections:
    """What the forked detection workers inherit."""

    models: dict
    eval_sets: list[EvalSet]
    cfg: EvaluateConfig


def _detect(work: Detections, task: tuple[str, int]):
    model_name, index = task
    cfg = work.cfg
    return detect_set(work.models[model_name], work.eval_sets[index], cfg.score_threshold, cfg.top_k, cfg.detection)


def detect_all(models: dict, eval_sets: list[EvalSet], cfg: EvaluateConfig, workers: int,
               progress: bool = True) -> dict[tuple[str, str], tuple[list[dict], float]]:
    """{(model, set): (results, seconds)} of `detect_set`, each model of `models` ({name: model})
    on each set, on `workers` processes."""
    tasks, cost = model_set_tasks(models, eval_sets)
    with tqdm(total=len(tasks), desc="detect", unit="set", disable=not progress) as bar:
        out = forked_map(_detect, Detections(models, eval_sets, cfg), tasks, workers, cost, progress=bar.update)
    return {(m, eval_sets[i].name): r for (m, i), r in zip(tasks, out)}
