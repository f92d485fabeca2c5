"""Hungarian matching of predictions to ground truth (one query per object).

The cost of assigning query i to object j is
``w_class * (-p_i(class_j)) + w_bbox * |box_i - box_j|_1 + w_giou * (-GIoU(box_i, box_j))``;
`scipy.optimize.linear_sum_assignment` finds the assignment of least total cost.
"""

from __future__ import annotations

import numpy as np
import torch
from scipy.optimize import linear_sum_assignment
from torch import nn

from drwlc.detr.box_ops import box_cxcywh_to_xyxy, generalized_box_iou


def assign(cost: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Least-cost one-to-one assignment for a (num_queries, num_targets) cost matrix.

    Returns (query indices, target indices), sorted by query index; every target is
    assigned when num_queries >= num_targets.
    """
    cost = np.asarray(cost, dtype=np.float64)
    if not np.all(np.isfinite(cost)):
        raise ValueError("matching cost has non-finite entries")
    rows, cols = linear_sum_assignment(cost)
    return rows.astype(np.int64), cols.astype(np.int64)


class HungarianMatcher(nn.Module):
    """The costs come from learn's `drwlc.detr.config.MatcherConfig` (`from_config`)."""

    def __init__(self, cost_class: float, cost_bbox: float, cost_giou: float):
        super().__init__()
        if cost_class == 0 and cost_bbox == 0 and cost_giou == 0:
            raise ValueError("all matching costs are zero")
        self.cost_class, self.cost_bbox, self.cost_giou = cost_class, cost_bbox, cost_giou

    @classmethod
    def from_config(cls, cfg) -> "HungarianMatcher":
        return cls(cfg.cost_class, cfg.cost_bbox, cfg.cost_giou)

    def cost_matrix(self, logits: torch.Tensor, boxes: torch.Tensor, target: dict) -> torch.Tensor:
        """logits (Q, K+1), boxes (Q, 4) and one image's targets (n objects) -> cost (Q, n)."""
        prob = logits.softmax(-1)
        cost = -self.cost_class * prob[:, target["labels"]]
        cost = cost + self.cost_bbox * torch.cdist(boxes, target["boxes"], p=1)
        giou = generalized_box_iou(box_cxcywh_to_xyxy(boxes), box_cxcywh_to_xyxy(target["boxes"]))
        return cost - self.cost_giou * giou

    @torch.no_grad()
    def forward(self, outputs: dict, targets: list[dict]) -> list[tuple[torch.Tensor, torch.Tensor]]:
        """outputs with pred_logits (B, Q, K+1) and pred_boxes (B, Q, 4); targets, one dict per
        image with labels (n,) and boxes (n, 4) -> per image (query indices, target indices)."""
        matches = []
        for logits, boxes, target in zip(outputs["pred_logits"], outputs["pred_boxes"], targets):
            if len(target["labels"]) == 0:
                empty = torch.zeros(0, dtype=torch.int64)
                matches.append((empty, empty))
                continue
            cost = self.cost_matrix(logits.float(), boxes.float(), target)
            rows, cols = assign(cost.cpu().numpy())
            matches.append((torch.from_numpy(rows), torch.from_numpy(cols)))
        return matches
