"""The paper_set stage: the paper protocol's evaluation set, NerfTree renders boxed by Eqs. 3 and 4.

`evaluate.paper_count` random viewpoints (`evaluate.paper_seed`) at the watch's render size, field
of view and distance, rendered by the NerfTree and labelled by the label_boxes algorithm with its
thresholds (views it rejects are left out), written as a COCO set: the renders and
``annotations.json``. Without ``paper`` among `evaluate.sets` or with no views, an empty set.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from drwlc.core.io import atomic_dir, write_json
from drwlc.core.machine import STAGE_THREADS
from drwlc.evaluation.config import EvaluateConfig

EMPTY = {"images": [], "annotations": [], "categories": []}


def paper_viewpoints(count: int, seed: int, gamma: float) -> np.ndarray:
    """(count, 3) random (theta, phi, gamma): theta in [0, 360), phi in [0, 90], at distance `gamma`."""
    rng = np.random.default_rng(np.random.SeedSequence([int(seed), 77]))
    return np.stack([rng.uniform(0, 360, count), rng.uniform(0, 90, count), np.full(count, gamma)], 1)


def render_paper_set(renderer, out: Path, count: int, seed: int, size: int, fov_deg: float, gamma: float,
                     label_cfg, batch_size: int = 16, root: Path | None = None) -> dict:
    """The paper's protocol rendered into `out` (`label_cfg`, a `drwlc.labels.morphology.LabelConfig`);
    its COCO labels, file names relative to `out`, also written to ``out/annotations.json``; `root`:
    where the folder will stand, as its labels record it (default `out`)."""
    from drwlc.labels.label_set import build_coco, label_watch
    from drwlc.watch.render import render_views

    render_views(renderer, paper_viewpoints(count, seed, gamma), size, fov_deg, batch_size, out)
    labels = build_coco(label_watch(out, label_cfg, progress=False)).to_dict()
    labels["info"]["image_root"] = str(root if root is not None else out)
    write_json(out / "annotations.json", labels)
    return labels


def run_paper_set(cfg: EvaluateConfig, label_cfg, nerf, watch, out) -> dict:
    """The stage: the paper set of `cfg` from the NerfTree in `nerf` and the watch's camera (`watch`)
    written to `out`; its labels."""
    import torch

    from drwlc.nerf import load_renderer
    from drwlc.watch.folder import read_watch_meta

    with atomic_dir(out) as tmp:  # a failed run leaves no half-written set
        if "paper" not in cfg.sets or not cfg.paper_count:
            write_json(tmp / "annotations.json", EMPTY)
            return EMPTY
        torch.set_num_threads(STAGE_THREADS)
        meta = read_watch_meta(watch, require=("size", "fov_deg", "gamma"), stage="paper_set")
        return render_paper_set(load_renderer(nerf), tmp, cfg.paper_count, cfg.paper_seed, meta["size"],
                                meta["fov_deg"], meta["gamma"], label_cfg, root=Path(out))
