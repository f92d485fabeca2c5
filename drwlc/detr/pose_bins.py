"""The binned viewpoint code: theta and phi classified over bins, each with a within-bin offset.

A regression of (sin theta, cos theta) answers an image that looks alike from two sides with the
mean of the two azimuths, which is neither (`drwlc.detr.pose`). A classifier over bins keeps both:
its distribution has two modes, and the top-K hypotheses (`hypotheses`) hand them to the refiner.

The raw head output of one query is ``2 * T + 2 * P + 1`` numbers (`BinnedPose.dim`):

* T theta logits over circular bins of width ``360 / T``, bin i centred on ``i * 360 / T`` (so
  bin 0 straddles the 0 / 360 seam), then T within-bin theta offsets, one per bin;
* P phi logits over bins of [0, 90] of width ``90 / P``, bin j centred on ``(j + 0.5) * 90 / P``,
  then P phi offsets;
* log(gamma / gamma_ref), regressed as in `drwlc.detr.pose`.

An offset is in bin widths from the bin's centre, [-0.5, 0.5] within the bin; the loss regresses
the true bin's offset only (the other bins' offsets mean nothing for this object). Decoding takes
the best bin and adds its offset, clamped to its bin.

Soft labels (`soft_labels`): a Gaussian of the distance from each bin centre to the true angle,
``sigma`` bin widths wide, normalised; for theta the distance is wrap-aware, so 355 and 5 degrees
are neighbours. The classification loss is the cross-entropy against them, so a prediction one
bin off costs little and the learnt distribution is smooth enough for its modes to mean something.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F

from drwlc.geometry.viewpoint import PHI_MAX, wrap_theta

THETA_RANGE = 360.0


def bin_centres(count: int, span: float, circular: bool) -> torch.Tensor:
    """Centres (count,) of `count` bins over [0, span): i * w when circular, (i + 0.5) * w when not."""
    width = span / count
    return (torch.arange(count, dtype=torch.float64) + (0.0 if circular else 0.5)) * width


def angle_to_bin(angle: torch.Tensor, count: int, span: float, circular: bool) -> tuple[torch.Tensor, torch.Tensor]:
    """Angles (...) in degrees -> (bin index (...) int64, offset from its centre in bin widths (...))."""
    width = span / count
    if circular:  # bin 0 straddles the seam: an angle just below 360 sits in it at a negative offset
        pos = wrap_theta(angle) / width + 0.5
        floor = torch.floor(pos)
        return floor.long().remainder(count), pos - floor - 0.5
    pos = angle / width
    idx = torch.floor(pos).clamp(0, count - 1)
    return idx.long(), pos - idx - 0.5


def bin_to_angle(idx: torch.Tensor, offset: torch.Tensor, count: int, span: float, circular: bool) -> torch.Tensor:
    """Bin indices and offsets (in bin widths, clamped to [-0.5, 0.5]) -> angles in degrees."""
    width = span / count
    angle = (idx.to(offset.dtype) + (0.0 if circular else 0.5) + offset.clamp(-0.5, 0.5)) * width
    return wrap_theta(angle) if circular else angle.clamp(0.0, span)


def soft_labels(angle: torch.Tensor, count: int, span: float, circular: bool, sigma: float) -> torch.Tensor:
    """Angles (n,) in degrees -> soft class targets (n, count): a Gaussian of the (wrap-aware when
    circular) distance to each bin centre, `sigma` bin widths wide, each row summing to 1."""
    centres = bin_centres(count, span, circular).to(angle)
    d = angle[:, None] - centres[None, :]
    if circular:
        d = torch.remainder(d + span / 2, span) - span / 2
    z = d / (sigma * span / count)
    weights = torch.exp(-0.5 * z * z)
    return weights / weights.sum(-1, keepdim=True)


class BinnedPose:
    """The binned code of one model: `theta_bins` x `phi_bins` bins, labels `sigma` bin widths wide."""

    name = "bins"

    def __init__(self, theta_bins: int, phi_bins: int, sigma: float, gamma_ref: float, logit_scale: float = 1.0,
                 feature_grad: float | None = 1.0):
        self.t, self.p, self.sigma, self.gamma_ref = int(theta_bins), int(phi_bins), float(sigma), float(gamma_ref)
        # The head's logit outputs are multiplied by this: soft labels one bin wide have log-odds that
        # span tens of nats over the circle, which unit-scale outputs reach only slowly (the racecar's
        # theta logits spanned 5.8 after 600 learn steps, a distribution about 35 degrees wide).
        self.logit_scale = float(logit_scale)
        # The scale multiplies the classifier's gradient into the shared layers too, where it drowned
        # the boxes' (racecar, learn clean mAP 0.72 with the regression, 0.58 with the bins):
        # `DETRDR._pose_features` scales it by this (None: 1 / logit_scale, unit-scale logits').
        self.feature_grad = 1.0 / self.logit_scale if feature_grad is None else float(feature_grad)
        self.dim = 2 * self.t + 2 * self.p + 1
        # Hypotheses closer than this many bins in both theta and phi are one mode (`hypotheses`).
        self.nms_radius = 1

    def split(self, raw: torch.Tensor) -> tuple[torch.Tensor, ...]:
        """raw (..., dim) -> theta logits (..., T, times `logit_scale`), theta offsets (..., T), phi logits (..., P),
        phi offsets (..., P), log gamma ratio (...)."""
        t, p, s = self.t, self.p, self.logit_scale
        return (s * raw[..., :t], raw[..., t:2 * t], s * raw[..., 2 * t:2 * t + p], raw[..., 2 * t + p:2 * t + 2 * p],
                raw[..., -1])

    def losses(self, raw: torch.Tensor, pose: torch.Tensor) -> dict:
        """raw (n, dim) and true viewpoints (n, 3) -> per-object terms theta, phi, gamma (n,): the
        soft-label cross-entropy of a bin plus the L1 of the true bin's offset; L1 of log gamma."""
        t_logit, t_off, p_logit, p_off, log_gamma = self.split(raw)
        theta, phi, gamma = pose.unbind(-1)
        out = {}
        for key, logit, off, angle, count, span, circular in (
                ("theta", t_logit, t_off, theta, self.t, THETA_RANGE, True),
                ("phi", p_logit, p_off, phi, self.p, PHI_MAX, False)):
            idx, offset = angle_to_bin(angle, count, span, circular)
            target = soft_labels(angle, count, span, circular, self.sigma)
            ce = -(target * F.log_softmax(logit, -1)).sum(-1)
            out[key] = ce + (off.gather(-1, idx[:, None])[:, 0] - offset).abs()
        out["gamma"] = (log_gamma - torch.log(gamma.clamp(min=1e-12) / self.gamma_ref)).abs()
        return out

    def decode(self, raw: torch.Tensor) -> torch.Tensor:
        """raw (..., dim) -> viewpoints (..., 3): each angle its best bin plus that bin's offset."""
        t_logit, t_off, p_logit, p_off, log_gamma = self.split(raw)
        ti, pi = t_logit.argmax(-1, keepdim=True), p_logit.argmax(-1, keepdim=True)
        theta = bin_to_angle(ti[..., 0], t_off.gather(-1, ti)[..., 0], self.t, THETA_RANGE, True)
        phi = bin_to_angle(pi[..., 0], p_off.gather(-1, pi)[..., 0], self.p, PHI_MAX, False)
        return torch.stack([theta, phi, self.gamma_ref * torch.exp(log_gamma)], -1)

    def hypotheses(self, raw: torch.Tensor, k: int) -> torch.Tensor:
        """raw (N, dim) -> the top-k viewpoints (N, k, 4) of (theta, phi, gamma, p), best first.

        p is the joint probability p(theta bin) p(phi bin) of the hypothesis' cell; after each pick
        the cells within `nms_radius` bins of it (theta wrapping round) are suppressed, so two
        hypotheses are at least a bin width apart in theta or phi. The first is `decode`'s pose.
        """
        t_logit, t_off, p_logit, p_off, log_gamma = self.split(raw)
        joint = t_logit.softmax(-1)[:, :, None] * p_logit.softmax(-1)[:, None, :]  # (N, T, P)
        n, r = joint.shape[0], self.nms_radius
        grid = joint.clone()
        rows = torch.arange(n, device=raw.device)
        out = []
        for _ in range(k):
            best = grid.reshape(n, -1).argmax(-1)
            ti, pi = best // self.p, best % self.p
            p = joint[rows, ti, pi]
            theta = bin_to_angle(ti, t_off[rows, ti], self.t, THETA_RANGE, True)
            phi = bin_to_angle(pi, p_off[rows, pi], self.p, PHI_MAX, False)
            out.append(torch.stack([theta, phi, self.gamma_ref * torch.exp(log_gamma), p], -1))
            dt = (torch.arange(self.t, device=raw.device)[None, :] - ti[:, None]).remainder(self.t)
            near_t = torch.minimum(dt, self.t - dt) <= r                                     # (N, T)
            near_p = (torch.arange(self.p, device=raw.device)[None, :] - pi[:, None]).abs() <= r  # (N, P)
            grid = grid.masked_fill(near_t[:, :, None] & near_p[:, None, :], -1.0)
        return torch.stack(out, 1)
