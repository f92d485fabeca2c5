"""The evaluation sets: the paper protocol's NerfTree renders, the test sets, your own images.

* ``paper``: the paper's protocol. Random viewpoints rendered by the NerfTree and boxed by
  the label_boxes algorithm with the same thresholds (a random watch set labelled by Eqs. 3
  and 4, built with `drwlc.watch` and `drwlc.labels`);
* the sets of `data/test/` with exact ground truth (`drwlc.testsets.stage`): ``clean``, the in-house
  clutter sets ``scenes`` and ``shadows``, the held-out ``photos`` and ``rooms_heldout`` (no
  training input shares their sources), and from a real capture ``capture_heldout`` and
  ``capture_composite``. A set the testsets stage did not make (its ``sets.json`` says why) is
  skipped with one line;
* your own test images (`evaluate.extra_sets`, `drwlc.formats.user_sets`).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from drwlc.core.errors import InputError
from drwlc.core.io import read_rgb
from drwlc.evaluation.config import ROLLED_SETS, EvaluateConfig
from drwlc.formats.coco import read_labels


@dataclass
class EvalSet:
    """Images (uint8 RGB, in label order) and their COCO labels."""

    name: str
    images: list[np.ndarray]
    labels: dict


def load_coco_set(name: str, folder: Path, annotations: str = "annotations.json") -> EvalSet:
    """A COCO labels file and its images; file names are relative to `folder`."""
    labels = read_labels(folder / annotations)
    images = [read_rgb(folder / im["file_name"]) for im in labels["images"]]
    return EvalSet(name, images, labels)


def rolled_coco_set(name: str, folder: Path, max_deg: float, seed: int) -> EvalSet:
    """The test set in `folder` with every image rolled (`drwlc.testsets.rolled`)."""
    from drwlc.core.io import read_mask
    from drwlc.testsets.rolled import rolled_set

    base = load_coco_set(name, folder)
    masks = {int(im["id"]): read_mask(folder / im["mask_file"]) for im in base.labels["images"]}
    images, labels, _ = rolled_set(base.images, base.labels, masks, max_deg, seed)
    return EvalSet(name, images, labels)


def paper_set(renderer, out_dir: Path, count: int, seed: int, size: int, fov_deg: float, gamma: float,
              label_cfg, batch_size: int = 16) -> EvalSet:
    """The paper's protocol: random NerfTree views boxed by Eqs. 3 and 4 (`label_cfg`, a
    `drwlc.labels.morphology.LabelConfig`; rejected views left out)."""
    from drwlc.labels.label_set import build_coco, label_watch
    from drwlc.watch.render import render_views

    rng = np.random.default_rng(np.random.SeedSequence([int(seed), 77]))
    viewpoints = np.stack([rng.uniform(0, 360, count), rng.uniform(0, 90, count), np.full(count, gamma)], 1)
    render_views(renderer, viewpoints, size, fov_deg, batch_size, out_dir)
    result = label_watch(out_dir, label_cfg, progress=False)
    labels = build_coco(result).to_dict()
    images = [read_rgb(out_dir / im["file_name"]) for im in labels["images"]]
    return EvalSet("paper", images, labels)


def set_intrinsics(eval_set: EvalSet, fov_deg: float) -> list:
    """The camera of each image of a set: its own intrinsics when the labels carry them (`K`,
    as the testsets stage writes), else square pixels, the principal point at the centre and
    `fov_deg` across (the paper protocol's renders)."""
    from drwlc.geometry.detection_pose import labels_intrinsics
    from drwlc.geometry.intrinsics import Intrinsics

    own = labels_intrinsics(eval_set.labels)
    return [own.get(int(im["id"])) or Intrinsics.from_fov((int(im["width"]), int(im["height"])), fov_deg)
            for im in eval_set.labels["images"]]


def load_eval_sets(cfg: EvaluateConfig, label_cfg, renderer, watch_meta: dict, test: Path, tmp: Path) -> list[EvalSet]:
    """The sets `cfg.sets` names, in order: the paper protocol rendered under `tmp`, the others from `test`."""
    import json

    made = test / "sets.json"
    skipped = json.loads(made.read_text()).get("skipped", {}) if made.is_file() else {}
    sets = []
    for name in cfg.sets:
        if name in skipped:
            print(f"evaluate: {name}: skipped, the testsets stage made none ({skipped[name]})")
        elif name == "paper":
            if cfg.paper_count:
                sets.append(paper_set(renderer, tmp / "paper", cfg.paper_count, cfg.paper_seed, watch_meta["size"],
                                      watch_meta["fov_deg"], watch_meta["gamma"], label_cfg))
        elif name in ROLLED_SETS:
            base = ROLLED_SETS[name]
            if base in skipped:
                print(f"evaluate: {name}: skipped, the testsets stage made no {base} ({skipped[base]})")
            elif not (test / base / "annotations.json").is_file():
                raise InputError(f"{test / base / 'annotations.json'}: test set not found (run the testsets stage)")
            else:
                sets.append(rolled_coco_set(name, test / base, cfg.roll_deg, cfg.paper_seed))
        elif (test / name / "annotations.json").is_file():
            sets.append(load_coco_set(name, test / name))
        else:
            raise InputError(f"{test / name / 'annotations.json'}: test set not found (run the testsets stage)")
    return sets


def load_user_sets(cfg: EvaluateConfig, folder: Path | None) -> list[EvalSet]:
    """Your own test images: the folders `cfg.extra_sets` names under `folder` (`drwlc.formats.user_sets`)."""
    from drwlc.formats.user_sets import extra_set_names, load_extra_set

    if folder is None:
        return []
    sets = []
    for name in extra_set_names(Path(folder), cfg.extra_sets):
        labels = load_extra_set(Path(folder) / name)
        images = [read_rgb(Path(folder) / name / im["file_name"]) for im in labels["images"]]
        sets.append(EvalSet(name, images, labels))
    return sets
