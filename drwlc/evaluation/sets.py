"""The evaluation sets: the paper protocol's NerfTree renders, the test sets, your own images.

* ``paper``: the paper's protocol. Random viewpoints rendered by the NerfTree and boxed by
  the label_boxes algorithm with the same thresholds (a random watch set labelled by Eqs. 3
  and 4, built with `drwlc.watch` and `drwlc.labels`), written by the paper_set stage
  (`drwlc.evaluation.paper_stage`);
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


def set_intrinsics(eval_set: EvalSet, fov_deg: float) -> list:
    """The camera of each image of a set: its own intrinsics when the labels carry them (`K`,
    as the testsets stage writes), else square pixels, the principal point at the centre and
    `fov_deg` across (the paper protocol's renders)."""
    from drwlc.geometry.detection_pose import labels_intrinsics
    from drwlc.geometry.intrinsics import Intrinsics

    own = labels_intrinsics(eval_set.labels)
    return [own.get(int(im["id"])) or Intrinsics.from_fov((int(im["width"]), int(im["height"])), fov_deg)
            for im in eval_set.labels["images"]]


def load_eval_sets(cfg: EvaluateConfig, test: Path, paper: Path | None = None) -> list[EvalSet]:
    """The sets `cfg.sets` names, in order: the paper protocol's from `paper` (the paper_set
    stage's folder; none there: no paper set), the others from `test`."""
    import json

    made = test / "sets.json"
    skipped = json.loads(made.read_text()).get("skipped", {}) if made.is_file() else {}
    sets = []
    for name in cfg.sets:
        if name in skipped:
            print(f"evaluate: {name}: skipped, the testsets stage made none ({skipped[name]})")
        elif name == "paper":
            if paper is not None and (Path(paper) / "annotations.json").is_file():
                found = load_coco_set("paper", Path(paper))
                if found.images:
                    sets.append(found)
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


def load_sets(cfg: EvaluateConfig, test, paper, extra) -> list[EvalSet]:
    """Every set a stage of the evaluation reads: `load_eval_sets`, then your own (`load_user_sets`)."""
    return load_eval_sets(cfg, Path(test), None if paper is None else Path(paper)) + load_user_sets(cfg, extra)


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


def refine_subset(eval_set: EvalSet, count: int) -> EvalSet:
    """The set's first `count` images and their labels (0 or more than it has: the whole set), those refined."""
    n = count or len(eval_set.images)
    if n >= len(eval_set.images):
        return eval_set
    labels = eval_set.labels
    keep = {int(im["id"]) for im in labels["images"][:n]}
    labels = {**labels, "images": labels["images"][:n],
              "annotations": [a for a in labels["annotations"] if int(a["image_id"]) in keep]}
    return EvalSet(eval_set.name, eval_set.images[:n], labels)


def set_pixels(eval_set: EvalSet) -> float:
    """The pixels of a set's images: its cost to detect or score."""
    return float(sum(im.shape[0] * im.shape[1] for im in eval_set.images))
