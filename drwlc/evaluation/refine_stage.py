"""The refine stage: the refined model's detections of each set's first images, refined.

`evaluate.refine_model`'s best detection of each image of a set's first `refine.subset` images
(its detections from the detect stage) is refined by render-and-compare through the NerfTree
(`drwlc.refine`), from the crop pose model's PnP pose too when there is one (`drwlc.croppose`);
the refinements and those crop poses are written as `drwlc.evaluation.refined` lays them out.
"""

from __future__ import annotations

from pathlib import Path

from drwlc.core.errors import InputError
from drwlc.core.machine import STAGE_THREADS, Machine
from drwlc.evaluation.config import EvaluateConfig
from drwlc.evaluation.detections import read_detections
from drwlc.evaluation.refine_sets import refine_sets
from drwlc.evaluation.refined import Refinements, write_refinements
from drwlc.evaluation.sets import load_sets


def run_refine(cfg: EvaluateConfig, refine_cfg, machine: Machine, detections, nerf, watch, test, paper, extra, out,
               times, crop_pose=None) -> Refinements:
    """The stage: `cfg.refine_model`'s detections (the detect stage's folder `detections`) of the sets
    (`test`, `paper`, `extra`) refined with the NerfTree in `nerf` and the crop pose model
    `crop_pose` (its model.pt, or None) into `out`, their times to `times`; `refine_cfg`, a
    `drwlc.refine.RefineConfig`."""
    import torch

    from drwlc.nerf import load_renderer
    from drwlc.watch.folder import read_watch_meta

    done = Refinements(cfg.refine_model, refine_cfg.subset, bool(refine_cfg.template_starts))
    if cfg.refine_model is not None:
        if not (Path(detections) / cfg.refine_model).is_dir():
            raise InputError(f"params.yaml: evaluate.refine_model={cfg.refine_model!r} is not one of the models "
                             f"the detect stage ran ({detections})")
        torch.set_num_threads(STAGE_THREADS)
        meta = read_watch_meta(watch, require=("fov_deg",), stage="refine")
        eval_sets = load_sets(cfg, test, paper, extra)
        found = {es.name: read_detections(detections, cfg.refine_model, es.name) for es in eval_sets}
        estimator = None
        if crop_pose is not None:
            from drwlc.croppose.pnp import CropPoseEstimator

            estimator = CropPoseEstimator.load(crop_pose)
        done.refined, done.crop, done.stats = refine_sets(load_renderer(nerf), refine_cfg, estimator, eval_sets,
                                                          found, meta["fov_deg"], machine.workers)
    write_refinements(out, times, done)
    return done
