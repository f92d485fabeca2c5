"""The labels of a whole watch set: Eqs. 3 and 4 over every render, as COCO and a rejected list.

Rejected images are left out of the COCO file altogether (an image without an annotation
would teach the detector that the object is absent); they are listed in the rejected list.
"""

from __future__ import annotations

import os
from collections import Counter
from dataclasses import dataclass, fields
from pathlib import Path
from typing import Iterable

import numpy as np
from tqdm import tqdm

from drwlc.core.errors import InputError
from drwlc.core.io import read_rgb
from drwlc.formats.coco import CocoBuilder
from drwlc.labels.morphology import ImageLabel, LabelConfig, OccupiedRegion, label_image, occupied_region
from drwlc.watch.folder import WatchSet, read_watch


def mean_image(paths: Iterable[Path], progress: bool = False) -> tuple[np.ndarray, tuple[int, int]]:
    """Mean (H, W, 3) float64 of RGB images on the 0..255 scale; InputError on mixed sizes."""
    total, shape, n, first = None, None, 0, None
    for path in tqdm(list(paths), desc="label_boxes: mean", unit="image", disable=not progress):
        rgb = read_rgb(path)
        if total is None:
            total, shape, first = np.zeros(rgb.shape, np.float64), rgb.shape, path
        elif rgb.shape != shape:
            raise InputError(f"{path}: render is {rgb.shape[1]}x{rgb.shape[0]} but {first} is "
                             f"{shape[1]}x{shape[0]}: the watch set mixes render sizes")
        total += rgb
        n += 1
    if n == 0:
        raise InputError("label_boxes: the watch set is empty")
    return total / n, (shape[0], shape[1])


@dataclass
class LabelSet:
    """The labels of a whole watch set."""

    watch: WatchSet
    cfg: LabelConfig
    occ: OccupiedRegion
    labels: list[ImageLabel]
    height: int
    width: int

    @property
    def boxes(self) -> list[list[float] | None]:
        return [lab.box if lab.accepted else None for lab in self.labels]

    @property
    def accepted(self) -> int:
        return sum(lab.accepted for lab in self.labels)


def label_watch(watch_dir: str | os.PathLike, cfg: LabelConfig, progress: bool = True,
                require_accepted: bool = True) -> LabelSet:
    """Eqs. 3 and 4 over a watch folder (see `drwlc.watch.folder.read_watch`).

    InputError if the set is empty, mixes render sizes, its mean image has no occupied
    region, or (with `require_accepted`) not one render passes.
    """
    watch = read_watch(watch_dir)
    paths = [watch.root / name for name in watch.file_names]
    mean, (h, w) = mean_image(paths, progress)
    occ = occupied_region(mean, cfg)
    if occ.box is None:
        raise InputError(f"{watch.root}: the mean of the {len(watch)} renders has no pixel darker than "
                         f"the T_occ level {occ.level:.1f}: no occupied region (is the object rendered?)")
    labels = [label_image(read_rgb(p), occ.box, cfg)
              for p in tqdm(paths, desc="label_boxes", unit="image", disable=not progress)]
    result = LabelSet(watch=watch, cfg=cfg, occ=occ, labels=labels, height=h, width=w)
    if require_accepted and result.accepted == 0:
        reasons = Counter(lab.reason.split(":")[0].split(" (")[0] for lab in labels)
        common = "; ".join(f"{n} x {r}" for r, n in reasons.most_common(3))
        raise InputError(f"{watch.root}: none of the {len(labels)} renders passed the label checks ({common})")
    return result


def build_coco(result: LabelSet) -> CocoBuilder:
    """COCO labels of the accepted renders, file names relative to the watch folder."""
    info = {"description": "drwlc morphological labels (DR-WLC Eqs. 3 and 4)",
            "image_root": str(result.watch.root), "occ_region": result.occ.box,
            "label_params": {f.name: getattr(result.cfg, f.name) for f in fields(LabelConfig)},
            "n_rendered": len(result.labels),
            "n_rejected": len(result.labels) - result.accepted}
    coco = CocoBuilder(info=info)
    for i, (name, vp, lab) in enumerate(zip(result.watch.file_names, result.watch.viewpoints, result.labels)):
        if not lab.accepted:
            continue
        alpha = name.replace("images/", "alpha/", 1)
        extra = {"alpha_file": alpha} if (result.watch.root / alpha).is_file() else {}
        image_id = coco.add_image(name, result.width, result.height, watch_index=result.watch.indices[i], **extra)
        coco.add_annotation(image_id, lab.box, *vp, close_kernel=lab.kernel, occ_ratio=lab.ratio)
    return coco


def rejected_list(result: LabelSet) -> list[dict]:
    """[{file, reason, index, theta, phi, gamma, attempts}] of the rejected renders."""
    out = []
    for i, (name, vp, lab) in enumerate(zip(result.watch.file_names, result.watch.viewpoints, result.labels)):
        if not lab.accepted:
            out.append({"file": name, "reason": lab.reason, "index": result.watch.indices[i],
                        "theta": float(vp[0]), "phi": float(vp[1]), "gamma": float(vp[2]),
                        "attempts": [[k, r] for k, r in lab.attempts]})
    return out


def label_summary(result: LabelSet) -> dict:
    """Counts for metrics.json, available with or without an audit."""
    n, acc = len(result.labels), result.accepted
    grown = sum(1 for lab in result.labels if lab.accepted and lab.kernel != result.cfg.close_kernel)
    return {"n_views": n, "n_accepted": acc, "n_rejected": n - acc, "share_rejected": (n - acc) / n,
            "share_grown_kernel": grown / acc if acc else None}
