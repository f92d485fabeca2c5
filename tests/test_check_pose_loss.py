"""The IoU pose loss of Eq. 5 against hand-computed values, and its seam."""

import pytest
import torch

from drwlc.check.pose_loss import iou_pose_loss, signed_theta_difference


def loss(pred, target, **kw):
    return float(iou_pose_loss(torch.tensor(pred, dtype=torch.float64),
                               torch.tensor(target, dtype=torch.float64), **kw))


def test_identical_poses_give_zero():
    for theta, phi in [(0.0, 10.0), (359.0, 45.0), (123.0, 90.0)]:
        assert loss([theta, phi], [theta, phi]) == pytest.approx(0.0, abs=1e-12)


def test_hand_computed_values():
    # target at the anchor (180), prediction 20 degrees more and phi 30 vs 40:
    # boxes 200 x 30 and 180 x 40, Inter = 180 * 30 = 5400, Union = 6000 + 7200 - 5400 = 7800.
    assert loss([200.0, 30.0], [180.0, 40.0]) == pytest.approx(1 - 5400 / 7800)
    # The paper's raw formula is recovered with anchor = target and no offset.
    assert loss([100.0, 20.0], [80.0, 60.0], theta_anchor=80.0) == pytest.approx(
        1 - (80 * 20) / (100 * 20 + 80 * 60 - 80 * 20))
    # With a phi offset both elevations shift before the ratio.
    assert loss([180.0, 0.0], [180.0, 10.0], phi_offset=90.0) == pytest.approx(1 - 90 / 100)


def test_seam_359_and_1_count_as_2_degrees_apart():
    across = loss([359.0, 30.0], [1.0, 30.0])
    inside = loss([179.0, 30.0], [181.0, 30.0])
    assert across == pytest.approx(inside)
    assert across < loss([5.0, 30.0], [1.0, 30.0])  # 4 degrees apart costs more
    assert signed_theta_difference(torch.tensor(359.0), torch.tensor(1.0)) == pytest.approx(-2.0)
    assert signed_theta_difference(torch.tensor(1.0), torch.tensor(359.0)) == pytest.approx(2.0)


def test_gradient_points_toward_the_target_across_the_seam():
    pred = torch.tensor([[358.0, 30.0]], requires_grad=True)
    iou_pose_loss(pred, torch.tensor([[2.0, 30.0]])).sum().backward()
    assert pred.grad[0, 0] < 0  # descending increases theta: 358 -> 360 = 0 -> 2
    pred = torch.tensor([[20.0, 50.0]], requires_grad=True)
    iou_pose_loss(pred, torch.tensor([[20.0, 40.0]])).sum().backward()
    assert pred.grad[0, 1] > 0 and torch.isfinite(pred.grad).all()


def _phi_gradient(cfg, phi_true: float, error: float = 2.0) -> float:
    """d(pose loss)/d(predicted phi) in 1/deg, through `CheckCriterion` as Checking runs it: one
    render, one query at the target's box, the prediction `error` degrees below the target's phi."""
    from drwlc.check.criterion import CheckCriterion
    from drwlc.detr import pose as pose_code
    from drwlc.detr.config import MatcherConfig
    from drwlc.detr.matcher import HungarianMatcher

    crit = CheckCriterion(cfg, 1, HungarianMatcher.from_config(MatcherConfig()), 1.3)
    box = torch.tensor([[[0.5, 0.5, 0.3, 0.2]]])
    phi = torch.tensor(phi_true - error, requires_grad=True)
    raw = pose_code.encode(torch.stack([torch.tensor(40.0), phi, torch.tensor(1.3)]), 1.3).reshape(1, 1, 4)
    outputs = {"pred_logits": torch.tensor([[[4.0, -4.0]]]), "pred_boxes": box, "pred_pose": raw}
    target = {"labels": torch.zeros(1, dtype=torch.int64), "boxes": box[0],
              "pose": torch.tensor([[40.0, phi_true, 1.3]])}
    losses = crit.pose_losses(outputs, [target])
    losses["iou"].backward()
    return abs(float(phi.grad))


def test_pose_losses_phi_gradient_near_the_top_views():
    """Eq. 5 pulls phi ~ 1 / phi: an 85-degree view gets a sixth of the gradient of a 15-degree one."""
    from drwlc.check.config import CheckConfig

    paper = CheckConfig()
    assert _phi_gradient(paper, 85.0) == pytest.approx(_phi_gradient(paper, 15.0) * 15 / 85, rel=0.05)  # the fade
    assert _phi_gradient(paper, 85.0) > 0
