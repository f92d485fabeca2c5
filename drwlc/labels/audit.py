"""The labels' audit: the morphological boxes against the true object's at the same viewpoints."""

from __future__ import annotations

from typing import Sequence

import numpy as np
from tqdm import tqdm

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


def true_boxes(simulator, viewpoints, size: int, fov_deg: float, batch_size: int = 64,
               progress: bool = True) -> list[list[float] | None]:
    """Boxes of the true object's masks rendered by `simulator` at the same viewpoints.

    `simulator.render_viewpoints(viewpoints, size, fov_deg)` -> (rgb, mask (N, H, W)).
    """
    vp = np.asarray(viewpoints, dtype=np.float64)
    boxes: list[list[float] | None] = []
    with tqdm(total=len(vp), desc="label_boxes: audit", unit="view", disable=not progress) as bar:
        for start in range(0, len(vp), batch_size):
            _, masks = simulator.render_viewpoints(vp[start:start + batch_size], size, fov_deg)
            boxes.extend(mask_to_box(m) for m in np.asarray(masks))
            bar.update(min(batch_size, len(vp) - start))
    return boxes
