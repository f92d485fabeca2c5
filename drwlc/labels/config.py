"""The `label_boxes` section of params.yaml: the paper's thresholds, the audit and the figure."""

from __future__ import annotations

from dataclasses import dataclass

from drwlc.core.config import knob
from drwlc.labels.morphology import LabelConfig


@dataclass(frozen=True)
class LabelBoxesConfig(LabelConfig):
    """The paper's morphology (Eqs. 3, 4): the occupied region by T_occ, the object by T_single, a box
    kept when its share inside the occupied region passes T_rect; then the audit and the figure."""

    audit: bool = knob(True, help="compare the boxes with the true object's (simulated capture only)")
    audit_object: str | None = knob(None, help="the true object's URDF (a real capture of it); null: capture.object")
    figure_count: int = knob(15, 1, 200, help="renders in reports/label_boxes/labelled.png")
