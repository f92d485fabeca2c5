"""The DETR-DR set loss.

After Hungarian matching, the loss has these terms, each with its own weight:

* ``ce``: cross-entropy of every query's class, the "no object" class down-weighted
  by ``eos_coef`` (most queries are unmatched);
* ``bbox``, ``giou``: L1 and generalized-IoU losses of the matched boxes;
* ``theta``, ``phi``, ``gamma``: the pose code's losses of the matched queries' raw pose
  outputs (`drwlc.detr.pose.RegressPose.losses`): L1 against (sin, cos) of theta, phi / 90
  and log(gamma / gamma_ref).

A term whose weight is 0 is not computed at all, so detection-only training (pose
weights 0, e.g. on composites whose pose is unknown) and pose-only training
(detection weights 0) are the same loss with different weights. A target may carry
``pose_weight`` (n,) to switch the pose terms per object within a mixed batch.
With ``aux`` the loss is added for every decoder layer (keys suffixed ``_0``, ``_1``...).
Box and pose terms are averaged over the number of objects (across processes when
running distributed), as in DETR.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import distributed as dist
from torch import nn

from drwlc.detr.box_ops import box_cxcywh_to_xyxy, generalized_box_iou
from drwlc.detr.matcher import HungarianMatcher
from drwlc.detr.pose import RegressPose

LOSS_TERMS = ("ce", "bbox", "giou", "theta", "phi", "gamma")
POSE_TERMS = ("theta", "phi", "gamma")


class SetCriterion(nn.Module):
    """weights: one per term of LOSS_TERMS (learn's come from `drwlc.detr.config.LossConfig`)."""

    def __init__(self, num_classes: int, matcher: HungarianMatcher, weights: dict, eos_coef: float,
                 aux: bool, gamma_ref: float):
        super().__init__()
        if set(weights) != set(LOSS_TERMS):
            raise ValueError(f"loss weights {sorted(weights)} must name exactly the terms {LOSS_TERMS}")
        self.num_classes, self.matcher, self.weights = num_classes, matcher, weights
        self.aux, self.gamma_ref = aux, gamma_ref
        self.pose_code = RegressPose(gamma_ref)
        class_weight = torch.ones(num_classes + 1)
        class_weight[-1] = eos_coef
        self.register_buffer("class_weight", class_weight)

    def forward(self, outputs: dict, targets: list[dict]) -> dict:
        """outputs of `DETRDR.forward`; targets, one dict per image with labels (n,), boxes (n, 4)
        normalised cxcywh, pose (n, 3) and optionally pose_weight (n,) ->
        dict of weighted loss terms (0-d tensors) and their sum under ``loss``."""
        num_boxes = self._num_boxes(targets, outputs["pred_boxes"].device)
        losses = self.layer_losses(outputs, targets, num_boxes)
        if self.aux:
            for i, aux_out in enumerate(outputs.get("aux_outputs", [])):
                losses.update({f"{k}_{i}": v for k, v in self.layer_losses(aux_out, targets, num_boxes).items()})
        losses["loss"] = sum(losses.values()) if losses else outputs["pred_boxes"].sum() * 0
        return losses

    def layer_losses(self, outputs: dict, targets: list[dict], num_boxes: float) -> dict:
        """The weighted terms of one decoder layer's outputs."""
        matches = self.matcher(outputs, targets)
        batch_idx = torch.cat([torch.full_like(q, i) for i, (q, _) in enumerate(matches)])
        query_idx = torch.cat([q for q, _ in matches])
        w, out = self.weights, {}
        if w["ce"]:
            out["ce"] = w["ce"] * self.loss_ce(outputs["pred_logits"], targets, matches, batch_idx, query_idx)
        matched = lambda key: torch.cat([t[key][j] for t, (_, j) in zip(targets, matches)])  # noqa: E731
        if w["bbox"] or w["giou"]:
            src = outputs["pred_boxes"][batch_idx, query_idx]
            tgt = matched("boxes").to(src)
            if w["bbox"]:
                out["bbox"] = w["bbox"] * F.l1_loss(src, tgt, reduction="sum") / num_boxes
            if w["giou"]:
                giou = torch.diag(generalized_box_iou(box_cxcywh_to_xyxy(src), box_cxcywh_to_xyxy(tgt)))
                out["giou"] = w["giou"] * (1 - giou).sum() / num_boxes
        if w["theta"] or w["phi"] or w["gamma"]:
            out.update(self.loss_pose(outputs["pred_pose"][batch_idx, query_idx], targets, matches, num_boxes))
        return out

    def loss_ce(self, logits, targets, matches, batch_idx, query_idx) -> torch.Tensor:
        """Cross-entropy over all queries; unmatched queries target "no object" (index K)."""
        target_classes = torch.full(logits.shape[:2], self.num_classes, dtype=torch.int64, device=logits.device)
        labels = torch.cat([t["labels"][j] for t, (_, j) in zip(targets, matches)]).to(logits.device)
        target_classes[batch_idx, query_idx] = labels
        return F.cross_entropy(logits.transpose(1, 2), target_classes, self.class_weight.to(logits))

    def loss_pose(self, raw: torch.Tensor, targets, matches, num_boxes: float) -> dict:
        """The pose code's per-object terms (theta, phi, gamma), weighted and averaged over the objects."""
        pose = torch.cat([t["pose"][j] for t, (_, j) in zip(targets, matches)]).to(raw)
        weight = torch.cat([t["pose_weight"][j] if "pose_weight" in t else torch.ones(len(j))
                            for t, (_, j) in zip(targets, matches)]).to(raw)
        # Objects without a pose label (weight 0, pose may be NaN) get a harmless placeholder,
        # so neither the loss nor its gradient sees a NaN.
        placeholder = torch.tensor([0.0, 45.0, self.gamma_ref]).to(pose)
        pose = torch.where((weight > 0)[:, None], pose, placeholder)
        parts = self.pose_code.losses(raw, pose)
        return {k: self.weights[k] * (weight * v).sum() / num_boxes for k, v in parts.items() if self.weights[k]}

    @staticmethod
    def _num_boxes(targets: list[dict], device) -> float:
        n = torch.tensor([float(sum(len(t["labels"]) for t in targets))], device=device)
        if dist.is_available() and dist.is_initialized():
            dist.all_reduce(n)
            n = n / dist.get_world_size()
        return max(float(n.item()), 1.0)
