"""The `label_boxes` section of params.yaml: the paper's thresholds, the audit and the figure."""

from __future__ import annotations

from dataclasses import dataclass

from drwlc.core.config import knob
from drwlc.labels.morphology import LabelConfig


@dataclass(frozen=True)
class LabelBoxesConfig(LabelConfig):
    """The `label_boxes` section of params.yaml: the thresholds, the audit and the figure."""

    audit: bool = knob(True)             # render the true object at the watch poses and compare boxes
    audit_object: str | None = knob(None)  # URDF of the true object; None: capture.object (skipped for a
    #                                        real capture, capture.source: folder)
    figure_count: int = knob(15, 1, 200)  # renders shown in the labelled figure
