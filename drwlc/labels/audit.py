"""The labels' audit: the morphological boxes against the true object's at the same viewpoints."""

from __future__ import annotations

from typing import Sequence

import numpy as np
from tqdm import tqdm

from drwlc.core.forked import forked_map
from drwlc.geometry.boxes import box_iou, mask_to_box

IOU_GOOD = 0.75


def audit_labels(pred_boxes: Sequence, true_boxes: Sequence, iou_good: float = IOU_GOOD) -> dict:
    """Compare the morphological boxes with the true boxes of the same viewpoints.

    `pred_boxes[i]` is the accepted box or None (rejected); `true_boxes[i]` the true
    object's box or None (the object is not in view). Views without a true box are left
    out of the IoU figures and counted in `n_no_object` (`n_false_boxes` of them got a
    box anyway). Over the views with a true box:

    * ``box_iou_mean``, ``box_iou_median``, ``box_iou_min``: over the accepted views only,
      the quality of the boxes the detector will learn from;
    * ``box_iou_mean_all``: rejected views count as IoU 0;
    * ``share_iou_ge_075``: share of all views whose box reaches IoU >= 0.75 (a rejected
      view counts as a miss); ``share_iou_ge_075_accepted``: the same among accepted;
    * ``share_rejected``: share of all views (with or without a true box) rejected.
    """
    if len(pred_boxes) != len(true_boxes):
        raise ValueError(f"{len(pred_boxes)} label boxes but {len(true_boxes)} true boxes")
    n = len(pred_boxes)
    ious, n_missed, n_no_object, n_false = [], 0, 0, 0
    for p, t in zip(pred_boxes, true_boxes):
        if t is None:
            n_no_object += 1
            n_false += p is not None
        elif p is None:
            n_missed += 1
        else:
            ious.append(float(box_iou(p, t)))
    ious_arr = np.asarray(ious)
    n_obj = len(ious) + n_missed
    good = int(np.sum(ious_arr >= iou_good))
    n_rejected = sum(p is None for p in pred_boxes)

    def stat(f):
        return float(f(ious_arr)) if ious_arr.size else None

    return {
        "n_views": n, "n_audited": n_obj, "n_no_object": n_no_object, "n_false_boxes": n_false,
        "box_iou_mean": stat(np.mean), "box_iou_median": stat(np.median), "box_iou_min": stat(np.min),
        "box_iou_mean_all": float(ious_arr.sum() / n_obj) if n_obj else None,
        "share_iou_ge_075": good / n_obj if n_obj else None,
        "share_iou_ge_075_accepted": good / len(ious) if ious else None,
        "share_rejected": n_rejected / n if n else None,
    }


_worker_simulator = None  # a forked worker's own simulator: pybullet's connection is its process's


def _batch_boxes(simulator, vp: np.ndarray, size: int, fov_deg: float, batch_size: int,
                 start: int) -> list[list[float] | None]:
    _, masks = simulator.render_viewpoints(vp[start:start + batch_size], size, fov_deg)
    return [mask_to_box(m) for m in np.asarray(masks)]


def _forked_batch_boxes(state, start: int) -> list[list[float] | None]:
    global _worker_simulator
    open_simulator, *args = state
    if _worker_simulator is None:
        _worker_simulator = open_simulator()
    return _batch_boxes(_worker_simulator, *args, start)


def true_boxes(simulator, viewpoints, size: int, fov_deg: float, batch_size: int = 64,
               progress: bool = True, workers: int = 1) -> list[list[float] | None]:
    """Boxes of the true object's masks rendered by `simulator` at the same viewpoints.

    `simulator.render_viewpoints(viewpoints, size, fov_deg)` -> (rgb, mask (N, H, W)); `simulator`
    is one, or a function opening one (e.g. ``functools.partial(Simulator, urdf)``), which each of
    `workers` > 1 forked processes calls for its own. A view is rendered alone, so the boxes are the
    same at any count.
    """
    vp = np.asarray(viewpoints, dtype=np.float64)
    starts = list(range(0, len(vp), batch_size))
    opens = isinstance(simulator, type) or not hasattr(simulator, "render_viewpoints")  # a class or a factory
    with tqdm(total=len(vp), desc="label_boxes: audit", unit="view", disable=not progress) as bar:
        def advance(_=1):
            bar.update(min(batch_size, len(vp) - bar.n))

        if opens and workers > 1:
            batches = forked_map(_forked_batch_boxes, (simulator, vp, size, fov_deg, batch_size), starts, workers,
                                 progress=advance)
        else:
            sim = simulator() if opens else simulator
            try:
                batches = []
                for start in starts:
                    batches.append(_batch_boxes(sim, vp, size, fov_deg, batch_size, start))
                    advance()
            finally:
                if opens and hasattr(sim, "close"):
                    sim.close()
    return [box for batch in batches for box in batch]
