"""The evaluate stage's work on every core: first each model on each set (and the refined model's
starts on each refined subset), then every refined image of every set, each list one pool of
forked workers (`drwlc.core.forked`) handed out costliest first. (Taken a set at a time and a model
at a time, the second core idled through the detections and through each set's last refinements.)

The results are those of one process (every item is independent, the workers on one torch thread
as the stage's own `evaluate.threads: 1`); only the measured times differ.
"""

from __future__ import annotations

from dataclasses import dataclass

from tqdm.auto import tqdm

from drwlc.core.forked import forked_map
from drwlc.detr.multiscale import detect_images
from drwlc.evaluation.config import EvaluateConfig
from drwlc.evaluation.scoring import ObjectModel, evaluate_model, refine_items, refine_subset, refined_from
from drwlc.evaluation.sets import EvalSet


@dataclass
class Detections:
    """What the forked detection workers inherit."""

    models: dict
    eval_sets: list[EvalSet]
    subsets: dict[str, EvalSet]
    cfg: EvaluateConfig
    obj: ObjectModel | None
    fov_deg: float
    symmetry: object
    start_top_k: int


def _detect(work: Detections, task: tuple[str, str, int]):
    kind, model_name, index = task
    model, es = work.models[model_name], work.eval_sets[index]
    cfg = work.cfg
    if kind == "score":
        return evaluate_model(model, es, cfg.score_threshold, cfg.top_k, work.obj, work.fov_deg, work.symmetry,
                              cfg.detection, cfg.bootstrap)
    subset = work.subsets[es.name]
    ids = [int(im["id"]) for im in subset.labels["images"]]
    return detect_images(model, subset.images, cfg.detection, cfg.score_threshold, work.start_top_k, ids)


def _pixels(images) -> float:
    return float(sum(im.shape[0] * im.shape[1] for im in images))


def detect_all(models: dict, eval_sets: list[EvalSet], cfg: EvaluateConfig, obj, fov_deg: float, symmetry,
               refine_model: str | None, refine_count: int, start_top_k: int, workers: int, progress: bool = True):
    """({(model, set): (metrics, results)} of `evaluate_model`, {set: the refined subset},
    {set: `refine_model`'s detections of that subset, `start_top_k` an image}); `refine_count`
    images a subset (0: all)."""
    subsets = {es.name: refine_subset(es, refine_count) for es in eval_sets} if refine_model else {}
    tasks = [("score", m, i) for m in models for i in range(len(eval_sets))]
    tasks += [("starts", refine_model, i) for i in range(len(eval_sets)) if refine_model]
    cost = [_pixels(eval_sets[i].images if kind == "score" else subsets[eval_sets[i].name].images)
            for kind, _, i in tasks]
    work = Detections(models, eval_sets, subsets, cfg, obj, fov_deg, symmetry, start_top_k)
    with tqdm(total=len(tasks), desc="evaluate: detect", unit="set", disable=not progress) as bar:
        out = forked_map(_detect, work, tasks, workers, cost, progress=bar.update)
    scores = {(m, eval_sets[i].name): r for (kind, m, i), r in zip(tasks, out) if kind == "score"}
    starts = {eval_sets[i].name: r for (kind, _, i), r in zip(tasks, out) if kind == "starts"}
    return scores, subsets, starts


def refine_all(refiner, subsets: dict[str, EvalSet], starts: dict[str, list], fov_deg: float, workers: int,
               progress: bool = True) -> dict[str, tuple[list, dict]]:
    """{set: (refined results, stats)} of every subset's images, refined in one pool."""
    from drwlc.refine.parallel import refine_images

    items = {name: refine_items(subset, starts[name], fov_deg) for name, subset in subsets.items()}
    flat = [item for name in items for item in items[name]]
    with tqdm(total=len(flat), desc="evaluate: refine", unit="image", disable=not progress) as bar:
        done = refine_images(refiner, flat, workers, progress=bar.update)
    out, at = {}, 0
    for name, its in items.items():
        out[name] = refined_from(its, done[at:at + len(its)])
        at += len(its)
    return out
