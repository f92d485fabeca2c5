"""The evaluate stage: each model on each evaluation set, and the refined model; reports and tables."""

from __future__ import annotations

import tempfile
from pathlib import Path

from drwlc.core.errors import InputError
from drwlc.core.io import atomic_write_text
from drwlc.evaluation.config import EvaluateConfig
from drwlc.evaluation.figures import error_curves, pr_figure, refine_figure, scenes_figure
from drwlc.evaluation.metrics import topk_recall
from drwlc.evaluation.parallel import detect_all, refine_all
from drwlc.evaluation.scoring import crop_results, load_object_model, pose_error_rows, precision_recall, scored
from drwlc.evaluation.sets import load_eval_sets, load_user_sets, set_intrinsics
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


def run_evaluate(cfg: EvaluateConfig, label_cfg, refine_cfg, models: dict, nerf, watch, test, reports,
                 symmetry=None, extra=None, crop_pose=None) -> dict:
    """The evaluate stage: each model of `models` ({name: checkpoint}) on each set, and
    `refined`, the model `cfg.refine_model` with render-and-compare refinement (`refine_cfg`,
    a `drwlc.refine.RefineConfig`); writes `reports`/evaluate/ (metrics.json, plot tables,
    figures) and `reports`/tables.md; returns the metrics {model: {set: {metric}}}. A declared
    `symmetry` (``capture.symmetry``) adds the errors modulo it. `crop_pose` (the crop_pose
    stage's model.pt) gives refinement its PnP start and the metrics a `crop` row: that pose
    before refinement, on the refined detections. The detections run on `cfg.workers` processes,
    the refinements on `refine_cfg.workers` (`drwlc.evaluation.parallel`)."""
    import torch

    from drwlc.detr.inference import load_model
    from drwlc.nerf import load_renderer
    from drwlc.watch.folder import read_watch_meta

    for name, path in models.items():
        if not Path(path).is_file():
            raise InputError(f"{path}: the {name} model is missing (run the {name} stage)")
    if cfg.refine_model is not None and cfg.refine_model not in models:
        raise InputError(f"params.yaml: evaluate.refine_model={cfg.refine_model!r} is not one of the models "
                         f"{', '.join(models)}")
    torch.set_num_threads(cfg.threads)
    meta = read_watch_meta(watch, require=("size", "fov_deg", "gamma"), stage="evaluate")
    renderer = load_renderer(nerf)
    with tempfile.TemporaryDirectory(prefix="drwlc-paper-") as tmp:
        eval_sets = load_eval_sets(cfg, label_cfg, renderer, meta, Path(test), Path(tmp)) + \
            load_user_sets(cfg, extra)
    obj = load_object_model(Path(test), symmetric=symmetry_period(symmetry) is not None)

    out = Path(reports) / "evaluate"
    loaded = {name: load_model(path) for name, path in models.items()}
    scores, subsets, starts = detect_all(loaded, eval_sets, cfg, obj, meta["fov_deg"], symmetry, cfg.refine_model,
                                         refine_cfg.subset, 1 + refine_cfg.query_starts, cfg.workers)
    metrics, rows, curves, scene_results = {}, [], {}, {}
    for model_name in models:
        for es in eval_sets:
            m, results = scores[model_name, es.name]
            metrics.setdefault(model_name, {})[es.name] = m
            rows += pose_error_rows(model_name, es, results, symmetry)
            curves[f"{model_name}/{es.name}"] = precision_recall(es.labels, results)
            scene_results.setdefault(model_name, {})[es.name] = (es, results)
            print(progress_line(f"{model_name}/{es.name}", m))
    refined_sets = {}
    if cfg.refine_model is not None:
        from drwlc.refine import Refiner

        estimator = None
        if crop_pose is not None:
            from drwlc.croppose.pnp import CropPoseEstimator

            estimator = CropPoseEstimator.load(crop_pose)
        refined = refine_all(Refiner(renderer, refine_cfg, estimator), subsets, starts, meta["fov_deg"],
                             refine_cfg.workers)
        for es in eval_sets:
            subset, (results, stats) = subsets[es.name], refined[es.name]
            if estimator is not None:
                crop = crop_results(subset, results, meta["fov_deg"])
                metrics.setdefault("crop", {})[es.name] = scored(subset, crop, loaded[cfg.refine_model], obj,
                                                                 meta["fov_deg"], symmetry, cfg.bootstrap)
                rows += pose_error_rows("crop", subset, crop, symmetry)
                c = metrics["crop"][es.name]
                print(f"evaluate: crop/{es.name}: rotation median {shown(c, 'rot_err_median_deg', 2)} deg, "
                      f"ADD-0.1d {shown(c, 'add_recall', 3)}")
            m = {**scored(subset, results, loaded[cfg.refine_model], obj, meta["fov_deg"], symmetry, cfg.bootstrap),
                 **stats}
            if refine_cfg.template_starts:
                m.update(topk_recall(subset.labels, results, symmetry, key="template_hypotheses", prefix="template_"))
            metrics.setdefault("refined", {})[es.name] = m
            rows += pose_error_rows("refined", subset, results, symmetry)
            refined_sets[es.name] = (subset, results)
            print(f"evaluate: refined/{es.name}: theta {shown(m, 'theta_mean_deg', 2)} (median "
                  f"{shown(m, 'theta_median_deg', 2)}) deg, phi {shown(m, 'phi_mean_deg', 2)} "
                  f"({shown(m, 'phi_median_deg', 2)}) deg, {shown(m, 'refine_ms_per_detection', 0)} ms a detection")

    write_csv(out / "pose_errors.csv", rows)
    write_csv(out / "pr_curve.csv", pr_table(curves))
    write_csv(out / "theta_error_hist.csv", histogram_table(rows, "theta_err", 20.0, 40))
    write_csv(out / "phi_error_hist.csv", histogram_table(rows, "phi_err", 10.0, 40))
    pr_figure(curves, out / "pr.png")
    error_curves(rows, out / "errors.png",
                 totals={(m, s): v["n_gt"] for m, sets in metrics.items() for s, v in sets.items() if v.get("n_gt")})
    last = list(models)[-1]
    # The figure shows `scenes` (clutter); without that set, the last set evaluated.
    by_set = scene_results.get(last, {})
    if by_set:
        es, results = by_set.get("scenes") or list(by_set.values())[-1]
        scenes_figure(loaded[last], renderer, es, results, out / "scenes.png", meta["fov_deg"],
                      count=cfg.figure_count)
    # refine.png is a declared output: without refinement it shows the last model's poses alone.
    if refined_sets:
        es, results = refined_sets.get("scenes") or list(refined_sets.values())[-1]
        unrefined = scene_results[cfg.refine_model][es.name][1]
        refine_figure(renderer, es, unrefined, results, set_intrinsics(es, meta["fov_deg"]), out / "refine.png",
                      count=min(cfg.figure_count, 6), model_name=cfg.refine_model)
    elif by_set:
        es, results = by_set.get("scenes") or list(by_set.values())[-1]
        refine_figure(renderer, es, results, None, set_intrinsics(es, meta["fov_deg"]), out / "refine.png",
                      count=min(cfg.figure_count, 6), model_name=last)
    atomic_write_text(Path(reports) / "tables.md", tables_markdown(metrics, meta.get("strategy"),
                                                                   paper_setting(meta, loaded), notes=SET_NOTES))
    write_metrics(out / "metrics.json", metrics)
    write_headline(out / "headline", metrics)
    return metrics
