"""DETR-DR building blocks: box ops, pose code, matcher, criterion, model shapes."""

import math

import numpy as np
import pytest
import torch

from drwlc.detr import pose as pose_code
from drwlc.detr.box_ops import box_cxcywh_to_xyxy, box_xyxy_to_cxcywh, generalized_box_iou
from drwlc.detr.config import LossConfig, MatcherConfig
from drwlc.detr.criterion import SetCriterion
from drwlc.detr.matcher import HungarianMatcher, assign
from drwlc.detr.model import DETRDR

TINY = dict(input_size=32, channels=[8, 8, 16, 16], d_model=16, nhead=2, enc_layers=1, dec_layers=2,
            ffn_dim=32, num_queries=4, dropout=0.0, gamma_ref=1.3)


def test_box_conversion_round_trip():
    b = torch.tensor([[0.5, 0.4, 0.2, 0.3], [0.1, 0.9, 0.05, 0.1]])
    xyxy = box_cxcywh_to_xyxy(b)
    assert torch.allclose(xyxy[0], torch.tensor([0.4, 0.25, 0.6, 0.55]))
    assert torch.allclose(box_xyxy_to_cxcywh(xyxy), b)


def test_giou_identical_is_one_and_loss_zero():
    b = torch.tensor([[0.1, 0.2, 0.5, 0.7], [0.3, 0.3, 0.4, 0.9]])
    giou = torch.diag(generalized_box_iou(b, b))
    assert torch.allclose(giou, torch.ones(2))
    assert torch.allclose(1 - giou, torch.zeros(2))


def test_giou_disjoint_loss_above_one():
    a = torch.tensor([[0.0, 0.0, 0.2, 0.2]])
    b = torch.tensor([[0.5, 0.5, 0.7, 0.7]])
    giou = generalized_box_iou(a, b)[0, 0]
    # IoU 0, enclosing 0.49, union 0.08: GIoU = -(0.41 / 0.49)
    assert giou.item() == pytest.approx(-0.41 / 0.49)
    assert 1 - giou.item() > 1.0


def test_pose_code_round_trip_and_no_seam():
    poses = torch.tensor([[359.5, 10.0, 1.3], [0.5, 0.0, 0.7], [180.0, 90.0, 2.6], [45.0, 45.0, 1.0]],
                         dtype=torch.float64)
    code = pose_code.encode(poses, gamma_ref=1.3)
    back = pose_code.decode(code, gamma_ref=1.3)
    assert torch.allclose(back, poses, atol=1e-9)
    # 359.5 and 0.5 are 1 degree apart: their codes are close (a 1-degree chord), not 359 degrees apart.
    chord = (code[0, :2] - code[1, :2]).norm().item()
    assert chord == pytest.approx(2 * math.sin(math.radians(0.5)), rel=1e-6)
    assert chord < 0.02
    assert code[2, 3].item() == pytest.approx(math.log(2.0))


def test_pose_activation_keeps_ranges():
    raw = torch.tensor([[3.0, -4.0, 50.0, -2.0], [0.0, 1e-3, -50.0, 3.0]])
    p = pose_code.raw_to_pose(raw, gamma_ref=1.3)
    assert ((p[:, 0] >= 0) & (p[:, 0] < 360)).all()
    assert ((p[:, 1] >= 0) & (p[:, 1] <= 90)).all()
    assert (p[:, 2] > 0).all()
    assert p[0, 0].item() == pytest.approx(math.degrees(math.atan2(3.0, -4.0)))


def test_phi_loss_has_gradient_when_far_off():
    """An elevation predicted far outside [0, 90] still gets pulled back (no saturated sigmoid)."""
    t = [{"labels": torch.tensor([0]), "boxes": torch.tensor([[0.5, 0.5, 0.2, 0.2]]),
          "pose": torch.tensor([[10.0, 0.0, 1.3]])}]
    out = _perfect_outputs(t, num_queries=2)
    raw = out["pred_pose"].clone()
    raw[0, 0, 2] = 12.0  # decodes to phi 90, the target is 0
    raw.requires_grad_(True)
    crit = set_criterion(ce=0, bbox=1, giou=0, theta=0, gamma=0)
    losses = crit({**out, "pred_pose": raw}, t)
    assert losses["phi"].item() == pytest.approx(LossConfig().phi * 12.0)
    losses["loss"].backward()
    assert raw.grad[0, 0, 2].item() > 0  # descending lowers phi
    assert pose_code.raw_to_pose(raw.detach(), 1.3)[0, 0, 1].item() == 90.0


MATCHER = HungarianMatcher.from_config(MatcherConfig())


def set_criterion(num_classes=1, aux=False, **weights):
    """learn's criterion with some weights changed."""
    return SetCriterion(num_classes, MATCHER, weights={**LossConfig().weights(), **weights}, eos_coef=0.1, aux=aux,
                        gamma_ref=1.3)


def test_assign_hand_made_costs():
    cost = np.array([[4.0, 1.0, 3.0],
                     [2.0, 0.0, 5.0],
                     [3.0, 2.0, 2.0]])
    rows, cols = assign(cost)
    # Optimum 1 + 2 + 2 = 5: q0->t1, q1->t0, q2->t2 (greedy row minima would collide on t1).
    assert rows.tolist() == [0, 1, 2] and cols.tolist() == [1, 0, 2]
    rect = np.array([[9.0, 9.0], [1.0, 9.0], [9.0, 9.0], [9.0, 0.5]])  # 4 queries, 2 targets
    rows, cols = assign(rect)
    assert dict(zip(rows.tolist(), cols.tolist())) == {1: 0, 3: 1}


def test_matcher_recovers_permutation():
    targets = [{"labels": torch.tensor([0, 0, 0]),
                "boxes": torch.tensor([[0.2, 0.2, 0.1, 0.1], [0.7, 0.3, 0.2, 0.2], [0.5, 0.8, 0.3, 0.1]])}]
    # Query 0 sits on target 2, query 1 on target 0, query 3 on target 1; query 2 is far from all.
    boxes = torch.tensor([[0.5, 0.8, 0.3, 0.1], [0.2, 0.2, 0.1, 0.1], [0.9, 0.9, 0.05, 0.05],
                          [0.7, 0.3, 0.2, 0.2]])
    logits = torch.zeros(1, 4, 2)
    (q, t), = MATCHER({"pred_logits": logits, "pred_boxes": boxes[None]}, targets)
    assert dict(zip(q.tolist(), t.tolist())) == {0: 2, 1: 0, 3: 1}
    empty = MATCHER({"pred_logits": logits, "pred_boxes": boxes[None]},
                               [{"labels": torch.zeros(0, dtype=torch.int64), "boxes": torch.zeros(0, 4)}])
    assert len(empty[0][0]) == 0


def _perfect_outputs(targets, num_queries=3, num_classes=1):
    logits = torch.full((len(targets), num_queries, num_classes + 1), -20.0)
    logits[..., -1] = 20.0
    boxes = torch.full((len(targets), num_queries, 4), 0.5)
    raw = torch.zeros(len(targets), num_queries, 4)
    for b, t in enumerate(targets):
        n = len(t["labels"])
        logits[b, :n, :] = -20.0
        logits[b, torch.arange(n), t["labels"]] = 20.0
        boxes[b, :n] = t["boxes"]
        code = pose_code.encode(t["pose"], 1.3)
        raw[b, :n, :2] = code[:, :2]
        raw[b, :n, 2] = code[:, 2]
        raw[b, :n, 3] = code[:, 3]
    return {"pred_logits": logits, "pred_boxes": boxes, "pred_pose": raw}


def _targets():
    return [{"labels": torch.tensor([0]), "boxes": torch.tensor([[0.4, 0.5, 0.2, 0.3]]),
             "pose": torch.tensor([[359.0, 30.0, 1.1]])},
            {"labels": torch.tensor([0, 0]), "boxes": torch.tensor([[0.2, 0.2, 0.1, 0.2], [0.7, 0.6, 0.3, 0.2]]),
             "pose": torch.tensor([[10.0, 60.0, 1.5], [200.0, 5.0, 1.3]])}]


def test_criterion_zero_for_perfect_predictions():
    crit = set_criterion(theta=2.0)
    losses = crit(_perfect_outputs(_targets()), _targets())
    for k in ("bbox", "giou", "theta", "phi", "gamma", "ce"):
        assert losses[k].item() == pytest.approx(0.0, abs=1e-4), k
    # A wrong theta is penalised on the circle: 359 vs 1 degrees is a small loss, 359 vs 179 a large one.
    t = _targets()
    t_near = [dict(t[0], pose=torch.tensor([[1.0, 30.0, 1.1]])), t[1]]
    t_far = [dict(t[0], pose=torch.tensor([[179.0, 30.0, 1.1]])), t[1]]
    near = crit(_perfect_outputs(t), t_near)["theta"].item()
    far = crit(_perfect_outputs(t), t_far)["theta"].item()
    assert 0 < near < 0.05 < far


def test_theta_loss_sees_the_raw_pair_not_its_direction():
    # The loss is on the head's raw (sin, cos), so a pose head that starts near the origin has a
    # finite gradient there and a pair of the right direction but the wrong length still costs:
    # a loss on the normalised pair is blind to the length and undefined at the origin.
    t = _targets()
    crit = set_criterion(ce=0, bbox=0, giou=0, theta=1.0, phi=0, gamma=0)
    out = _perfect_outputs(t)
    right = crit(out, t)["theta"].item()
    long = out["pred_pose"].clone()
    long[..., :2] *= 2.0
    assert right == pytest.approx(0.0, abs=1e-5) and crit({**out, "pred_pose": long}, t)["theta"].item() > 0.5
    origin = out["pred_pose"].clone()
    origin[..., :2] = 0.0
    origin.requires_grad_(True)
    loss = crit({**out, "pred_pose": origin}, t)["theta"]
    loss.backward()
    assert torch.isfinite(origin.grad).all() and origin.grad[..., :2].abs().sum() > 0


def test_criterion_switchable_terms_and_pose_weight():
    t = _targets()
    out = _perfect_outputs(t)
    det_only = set_criterion(theta=0, phi=0, gamma=0)(out, t)
    assert set(det_only) == {"ce", "bbox", "giou", "loss"}
    pose_only = set_criterion(ce=0, bbox=0, giou=0)(out, t)
    assert set(pose_only) == {"theta", "phi", "gamma", "loss"}
    # Objects without pose labels (NaN) switched off per object: loss and gradient stay finite.
    t_nan = [dict(t[0], pose=torch.full((1, 3), float("nan")), pose_weight=torch.zeros(1)), t[1]]
    raw = out["pred_pose"].clone().requires_grad_(True)
    losses = set_criterion()({**out, "pred_pose": raw}, t_nan)
    losses["loss"].backward()
    assert torch.isfinite(losses["loss"]) and torch.isfinite(raw.grad).all()


def _pose_gradients(model, images, scale: float):
    """The pose output and the backbone's and pose head's gradients of a pose-only loss, with
    the pose gradient into the shared layers scaled by `scale` (`DETRDR.pose_feature_grad`)."""
    model.zero_grad()
    model.pose_feature_grad = scale
    out = model(images)["pred_pose"]
    out.square().sum().backward()
    backbone = [p.grad.clone() for p in model.backbone.parameters() if p.grad is not None]
    head = [p.grad.clone() for p in model.pose_head.parameters()]
    return out.detach(), backbone, head


def test_detached_pose_features_train_the_pose_head_alone():
    torch.manual_seed(0)
    model = DETRDR.from_config({**TINY, "num_classes": 1})
    images = torch.rand(2, 3, 32, 32)

    def grads(detach: bool):
        _, backbone, head = _pose_gradients(model, images, 0.0 if detach else 1.0)
        return float(sum(g.abs().sum() for g in backbone)), float(sum(g.abs().sum() for g in head))

    assert all(g > 0 for g in grads(False))
    backbone, head = grads(True)
    assert backbone == 0 and head > 0


def test_pose_feature_grad_scales_only_the_shared_layers_gradient():
    torch.manual_seed(0)
    model = DETRDR.from_config({**TINY, "num_classes": 1})
    images = torch.rand(2, 3, 32, 32)

    def run(scale: float):
        return _pose_gradients(model, images, scale)

    full, backbone_full, head_full = run(1.0)
    scaled, backbone_scaled, head_scaled = run(0.25)
    assert torch.equal(full, scaled)                      # the forward pass is untouched
    assert all(torch.allclose(a, b) for a, b in zip(head_full, head_scaled))
    assert all(torch.allclose(0.25 * a, b, atol=1e-7) for a, b in zip(backbone_full, backbone_scaled))
    assert any(a.abs().sum() > 0 for a in backbone_full)
    _, backbone_none, _ = run(0.0)
    assert all(b.abs().sum() == 0 for b in backbone_none)


def test_model_shapes_and_aux_losses():
    torch.manual_seed(0)
    model = DETRDR.from_config({**TINY, "num_classes": 2})
    out = model(torch.rand(2, 3, 32, 32))
    assert out["pred_logits"].shape == (2, 4, 3)
    assert out["pred_boxes"].shape == (2, 4, 4) and ((out["pred_boxes"] > 0) & (out["pred_boxes"] < 1)).all()
    assert out["pred_pose"].shape == (2, 4, 4)
    assert len(out["aux_outputs"]) == 1
    pose = model.decode_pose(out["pred_pose"])
    assert pose.shape == (2, 4, 3)
    targets = [{"labels": torch.tensor([1]), "boxes": torch.tensor([[0.5, 0.5, 0.2, 0.2]]),
                "pose": torch.tensor([[10.0, 20.0, 1.3]])},
               {"labels": torch.zeros(0, dtype=torch.int64), "boxes": torch.zeros(0, 4), "pose": torch.zeros(0, 3)}]
    losses = set_criterion(num_classes=2, aux=True)(out, targets)
    assert "ce_0" in losses and "theta_0" in losses
    losses["loss"].backward()
    assert all(p.grad is not None for p in model.parameters())
