"""The label_boxes stage: the watch set's boxes as COCO, their audit and figure."""

from __future__ import annotations

from functools import partial
from pathlib import Path

from drwlc.core.errors import InputError
from drwlc.labels.audit import audit_labels, true_boxes
from drwlc.labels.config import LabelBoxesConfig
from drwlc.labels.figure import labelled_figure
from drwlc.labels.label_set import build_coco, label_summary, label_watch, rejected_list


def run_label_boxes(cfg: LabelBoxesConfig, capture, watch, labels, reports, progress: bool = True,
                    workers: int = 1) -> dict:
    """The label_boxes stage: Eqs. 3 and 4 over the watch folder `watch`, the COCO labels and the
    rejected list into `labels`, and `reports`/metrics.json + labelled.png (with the audit against
    the true object when there is one: a simulated capture, or `audit_object`). Returns the metrics."""
    result = label_watch(watch, cfg, progress=progress)
    metrics = label_summary(result)
    truth = None
    # A real capture (capture.source: folder) has no true object to render unless audit_object names one.
    if cfg.audit and (cfg.audit_object or capture.source == "simulate"):
        fov = result.watch.meta.get("fov_deg")
        if fov is None:
            raise InputError(f"{Path(watch) / 'watch.json'}: no fov_deg, which label_boxes.audit needs")
        from drwlc.sim.simulator import Simulator

        truth = true_boxes(partial(Simulator, cfg.audit_object or capture.object), result.watch.viewpoints,
                           result.width, fov, progress=progress, workers=workers)
        metrics.update(audit_labels(result.boxes, truth))
    from drwlc.core.io import write_json

    build_coco(result).write(Path(labels) / "labels.json")
    write_json(Path(labels) / "rejected.json", rejected_list(result))
    write_json(Path(reports) / "metrics.json", metrics)
    labelled_figure(result, Path(reports) / "labelled.png", count=cfg.figure_count, truth=truth)
    return metrics
