"""The evaluate stage: the scores of the detect and refine stages' outputs; reports and tables.

Each model's detections of each set (the detect stage), and the refined model's refinements and
crop poses of each set's first images (the refine stage), scored against the sets' labels:
reports/evaluate/ (metrics.json, headline/, the plot tables, figures) and reports/tables.md.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from tqdm.auto import tqdm

from drwlc.core.errors import InputError
from drwlc.core.forked import forked_map
from drwlc.core.io import atomic_write_text
from drwlc.core.machine import STAGE_THREADS, Machine
from drwlc.evaluation.config import EvaluateConfig
from drwlc.evaluation.detect import model_set_tasks
from drwlc.evaluation.detections import read_detections, read_times
from drwlc.evaluation.figures import error_curves, pr_figure, refine_figure, scenes_figure
from drwlc.evaluation.metrics import topk_recall
from drwlc.evaluation.models import load_models
from drwlc.evaluation.refined import Refinements, read_refinements
from drwlc.evaluation.scoring import (
    ObjectModel,
    load_object_model,
    model_metrics,
    pose_error_rows,
    precision_recall,
    scored,
)
from drwlc.evaluation.sets import EvalSet, load_sets, refine_subset, set_intrinsics
from drwlc.evaluation.tables import (
    SET_NOTES,
    histogram_table,
    paper_setting,
    pr_table,
    progress_line,
    shown,
    tables_markdown,
    write_csv,
    write_headline,
    write_metrics,
)
from drwlc.geometry.symmetry import symmetry_period


@dataclass
class Scores:
    """What the forked scoring workers inherit: {(model, set): (results, seconds)} of the detect stage."""

    models: dict
    eval_sets: list[EvalSet]
    found: dict
    obj: ObjectModel | None
    fov_deg: float
    symmetry: object
    resamples: int


def _score(work: Scores, task: tuple[str, int]) -> dict:
    model_name, index = task
    es = work.eval_sets[index]
    results, seconds = work.found[model_name, es.name]
    return model_metrics(es, results, seconds, work.models[model_name], work.obj, work.fov_deg, work.symmetry,
                         work.resamples)


def score_all(models: dict, eval_sets: list[EvalSet], found: dict, obj, fov_deg: float, symmetry, resamples: int,
              workers: int, progress: bool = True) -> dict[tuple[str, str], dict]:
    """{(model, set): `model_metrics`} of `found` {(model, set): (results, seconds)}, each model's
    scores on each set on `workers` forked processes handed out costliest first (`drwlc.core.forked`:
    the results of one process)."""
    tasks, cost = model_set_tasks(models, eval_sets)
    work = Scores(models, eval_sets, found, obj, fov_deg, symmetry, resamples)
    with tqdm(total=len(tasks), desc="evaluate: score", unit="set", disable=not progress) as bar:
        out = forked_map(_score, work, tasks, workers, cost, progress=bar.update)
    return {(m, eval_sets[i].name): r for (m, i), r in zip(tasks, out)}


def score_refinements(done: Refinements, eval_sets: list, model, obj, fov_deg: float, symmetry, resamples: int,
                      metrics: dict, rows: list) -> dict:
    """The `crop` and `refined` rows of `done` into `metrics` ({model: {set: {metric}}}) and their pose
    errors into `rows`; {set: (the refined subset, its refined results)}."""
    refined_sets = {}
    for es in eval_sets:
        if es.name not in done.refined:
            continue
        subset, results = refine_subset(es, done.subset), done.refined[es.name]
        if es.name in done.crop:
            crop = done.crop[es.name]
            metrics.setdefault("crop", {})[es.name] = scored(subset, crop, model, obj, fov_deg, symmetry, resamples)
            rows += pose_error_rows("crop", subset, crop, symmetry)
            c = metrics["crop"][es.name]
            print(f"evaluate: crop/{es.name}: rotation median {shown(c, 'rot_err_median_deg', 2)} deg, "
                  f"ADD-0.1d {shown(c, 'add_recall', 3)}")
        m = {**scored(subset, results, model, obj, fov_deg, symmetry, resamples), **done.stats[es.name]}
        if done.template_hypotheses:
            m.update(topk_recall(subset.labels, results, symmetry, key="template_hypotheses", prefix="template_"))
        metrics.setdefault("refined", {})[es.name] = m
        rows += pose_error_rows("refined", subset, results, symmetry)
        refined_sets[es.name] = (subset, results)
        print(f"evaluate: refined/{es.name}: theta {shown(m, 'theta_mean_deg', 2)} (median "
              f"{shown(m, 'theta_median_deg', 2)}) deg, phi {shown(m, 'phi_mean_deg', 2)} "
              f"({shown(m, 'phi_median_deg', 2)}) deg, {shown(m, 'refine_ms_per_detection', 0)} ms a detection")
    return refined_sets


def write_figures(out: Path, loaded: dict, renderer, metrics: dict, rows: list, curves: dict, scene_results: dict,
                  refined_sets: dict, refine_model: str | None, fov_deg: float, count: int) -> None:
    """pr.png, errors.png, scenes.png and refine.png under `out`."""
    pr_figure(curves, out / "pr.png")
    error_curves(rows, out / "errors.png",
                 totals={(m, s): v["n_gt"] for m, sets in metrics.items() for s, v in sets.items() if v.get("n_gt")})
    last = list(loaded)[-1]
    # The figure shows `scenes` (clutter); without that set, the last set evaluated.
    by_set = scene_results.get(last, {})
    if by_set:
        es, results = by_set.get("scenes") or list(by_set.values())[-1]
        scenes_figure(loaded[last], renderer, es, results, out / "scenes.png", fov_deg, count=count)
    # refine.png is a declared output: without refinement it shows the last model's poses alone.
    if refined_sets:
        es, results = refined_sets.get("scenes") or list(refined_sets.values())[-1]
        unrefined = scene_results[refine_model][es.name][1]
        refine_figure(renderer, es, unrefined, results, set_intrinsics(es, fov_deg), out / "refine.png",
                      count=min(count, 6), model_name=refine_model)
    elif by_set:
        es, results = by_set.get("scenes") or list(by_set.values())[-1]
        refine_figure(renderer, es, results, None, set_intrinsics(es, fov_deg), out / "refine.png",
                      count=min(count, 6), model_name=last)


def run_evaluate(cfg: EvaluateConfig, machine: Machine, models: dict, detections, times, refined, refine_times,
                 nerf, watch, test, paper, extra, reports, symmetry=None) -> dict:
    """The evaluate stage: each model of `models` ({name: checkpoint}) scored on each set (`test`,
    `paper`, `extra`) from its detections (the detect stage's folder `detections` and `times`), and the
    refined model's `crop` and `refined` rows from the refine stage's folder `refined` (and
    `refine_times`); writes
    `reports`/evaluate/ (metrics.json, plot tables, figures) and `reports`/tables.md; returns the
    metrics {model: {set: {metric}}}. A declared `symmetry` (``capture.symmetry``) adds the errors
    modulo it. The scoring runs on `machine.workers` processes (`score_all`)."""
    import torch

    from drwlc.nerf import load_renderer
    from drwlc.watch.folder import read_watch_meta

    loaded = load_models(models)
    torch.set_num_threads(STAGE_THREADS)
    meta = read_watch_meta(watch, require=("size", "fov_deg", "gamma"), stage="evaluate")
    renderer = load_renderer(nerf)
    eval_sets = load_sets(cfg, test, paper, extra)
    obj = load_object_model(Path(test), symmetric=symmetry_period(symmetry) is not None)
    took = read_times(times)
    found = {(m, es.name): (read_detections(detections, m, es.name), float(took[m][es.name]))
             for m in models for es in eval_sets}
    done = read_refinements(refined, refine_times)

    out = Path(reports) / "evaluate"
    scores = score_all(loaded, eval_sets, found, obj, meta["fov_deg"], symmetry, cfg.bootstrap, machine.workers)
    metrics, rows, curves, scene_results = {}, [], {}, {}
    for model_name in models:
        for es in eval_sets:
            m, results = scores[model_name, es.name], found[model_name, es.name][0]
            metrics.setdefault(model_name, {})[es.name] = m
            rows += pose_error_rows(model_name, es, results, symmetry)
            curves[f"{model_name}/{es.name}"] = precision_recall(es.labels, results)
            scene_results.setdefault(model_name, {})[es.name] = (es, results)
            print(progress_line(f"{model_name}/{es.name}", m))
    refined_sets = {}
    if done.model is not None:
        if done.model not in loaded:
            raise InputError(f"{refined}: refinements of the {done.model} model, not one of {', '.join(models)}")
        refined_sets = score_refinements(done, eval_sets, loaded[done.model], obj, meta["fov_deg"], symmetry,
                                         cfg.bootstrap, metrics, rows)

    write_csv(out / "pose_errors.csv", rows)
    write_csv(out / "pr_curve.csv", pr_table(curves))
    write_csv(out / "theta_error_hist.csv", histogram_table(rows, "theta_err", 20.0, 40))
    write_csv(out / "phi_error_hist.csv", histogram_table(rows, "phi_err", 10.0, 40))
    write_figures(out, loaded, renderer, metrics, rows, curves, scene_results, refined_sets, done.model,
                  meta["fov_deg"], cfg.figure_count)
    atomic_write_text(Path(reports) / "tables.md", tables_markdown(metrics, meta.get("strategy"),
                                                                   paper_setting(meta, loaded), notes=SET_NOTES))
    write_metrics(out / "metrics.json", metrics)
    write_headline(out / "headline", metrics)
    return metrics
