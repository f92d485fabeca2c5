"""The Checking losses: pose-only on clean NerfTree renders, detection-only on composites.

* Renders: each render's object (its box from the render's alpha) is matched to a query
  (`HungarianMatcher`, as in learn); the matched query's decoded (theta, phi) enter the
  paper's IoU loss (`drwlc.check.pose_loss`, Eq. 5) and gamma an L1 loss relative to
  gamma_ref (learn's own pose loss instead of Eq. 5, or beside it, measured worse:
  docs/experiments.md, "Checking variants").
* Composites: class cross-entropy and GIoU (and L1 box, weight 0 by default) through
  learn's `SetCriterion`, with every pose weight 0, so composites never touch the pose loss
  (the paper's split). ``composite_pose`` (not the paper's) also puts the pose terms on
  the composites, whose pasted objects keep their renders' viewpoints: the pose branches
  then see clutter too.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
from torch import nn

from drwlc.check.config import CheckConfig
from drwlc.check.pose_loss import iou_pose_loss
from drwlc.detr.criterion import SetCriterion
from drwlc.detr.matcher import HungarianMatcher
from drwlc.detr.pose import RegressPose

POSE_TERMS = ("iou", "gamma")
DETECTION_TERMS = ("ce", "giou", "bbox")
TERMS = POSE_TERMS + DETECTION_TERMS


@dataclass
class CheckTargets:
    """One step's targets: the first `pose_count` images are renders, the rest composites."""

    pose_count: int
    pose: list[dict]
    composite: list[dict]


class CheckCriterion(nn.Module):
    def __init__(self, cfg: CheckConfig, num_classes: int, matcher: HungarianMatcher, gamma_ref: float):
        super().__init__()
        self.cfg, self.matcher, self.gamma_ref = cfg, matcher, float(gamma_ref)
        self.pose_code = RegressPose(gamma_ref)
        w = cfg.loss
        self.detection = SetCriterion(num_classes, matcher, eos_coef=w.eos_coef, aux=True, gamma_ref=gamma_ref,
                                      weights={"ce": w.ce, "bbox": w.bbox, "giou": w.giou,
                                               "theta": 0.0, "phi": 0.0, "gamma": 0.0})

    def pose_losses(self, outputs: dict, targets: list[dict]) -> dict:
        """Last-layer outputs on renders (B images) and their targets (labels, boxes, pose) ->
        weighted terms iou, gamma (0-d tensors)."""
        w, out = self.cfg.loss, {}
        matches = self.matcher(outputs, targets)
        b = torch.cat([torch.full_like(q, i) for i, (q, _) in enumerate(matches)])
        q = torch.cat([q for q, _ in matches])
        n = max(1, int(b.numel()))
        pred = self.pose_code.decode(outputs["pred_pose"][b, q])  # (n, 3)
        true = torch.cat([t["pose"][j] for t, (_, j) in zip(targets, matches)]).to(pred)
        if w.iou:
            out["iou"] = w.iou * iou_pose_loss(pred[:, :2], true[:, :2], phi_offset=w.phi_offset).sum() / n
        if w.gamma:
            out["gamma"] = w.gamma * ((pred[:, 2] - true[:, 2]).abs() / self.gamma_ref).sum() / n
        return out

    def forward(self, outputs: dict, targets: CheckTargets) -> dict:
        """outputs of `DETRDR.forward` on B = pose_count renders followed by composites ->
        dict of the weighted terms (TERMS) and their sum under ``loss``."""
        pose_count, pose_targets, composite_targets = targets.pose_count, targets.pose, targets.composite
        first = {k: v[:pose_count] for k, v in outputs.items() if k != "aux_outputs"}
        rest = {k: v[pose_count:] for k, v in outputs.items() if k != "aux_outputs"}
        rest["aux_outputs"] = [{k: v[pose_count:] for k, v in a.items()} for a in outputs.get("aux_outputs", [])]
        losses = {}
        if self.cfg.composite_pose and composite_targets:
            everything = {k: v for k, v in outputs.items() if k != "aux_outputs"}
            losses.update(self.pose_losses(everything, list(pose_targets) + list(composite_targets)))
        elif pose_count:
            losses.update(self.pose_losses(first, pose_targets))
        if self.cfg.render_detection and pose_count:
            rest, composite_targets = outputs, list(pose_targets) + list(composite_targets)
        if composite_targets:
            det = self.detection(rest, composite_targets)
            for key in DETECTION_TERMS:
                parts = [v for k, v in det.items() if k == key or k.startswith(key + "_")]
                if parts:
                    losses[key] = sum(parts)
        zero = outputs["pred_boxes"].sum() * 0.0
        losses["loss"] = sum(losses.values()) if losses else zero
        return losses
