"""The viewpoint encoding that DETR-DR's pose head regresses.

A viewpoint (theta, phi, gamma) in degrees and scene units (`drwlc.geometry`) is
encoded as a 4-vector, the pose code:

* (sin theta, cos theta): azimuth on the unit circle, so 359.5 and 0.5 degrees are
  neighbours and there is no seam at 0 / 360;
* phi / 90: elevation as a fraction of [0, 90]; the head regresses it linearly and
  decoding clamps it to [0, 1], so a prediction always lies in the valid range. No
  sigmoid: a quarter of the watch views sit at phi = 0 and a quarter at 90, targets a
  sigmoid only reaches at infinity, and an L1 loss through a sigmoid saturated at the
  wrong end has no gradient, which left phi unlearnt in trial runs;
* log(gamma / gamma_ref): distance relative to a reference radius (the rig radius);
  decoding with exp keeps gamma positive, and an L1 loss on it is a relative error.

The head's raw output (..., 4) becomes a code with `activate`, a code becomes a
viewpoint with `decode`; `encode` maps labels to codes for the loss.

The loss (`drwlc.detr.criterion`) compares the raw output with the target code, the
(sin, cos) pair not normalised; decoding with atan2 ignores its length anyway. With the
pair normalised first, a pose head whose output does not yet depend on the image sits
where the loss's gradient, averaged over azimuths spread round the circle, cancels:
on the teddy, the mug, the A1 and the Kuka it never left that point (theta loss at its
random-guess 8.1, clean theta errors spread evenly over 0-180 degrees) and only the
racecar's strong colour cues broke out. The raw pair starts near the origin, L1's best
constant, and any feature that correlates with the azimuth pulls it out: in the objects
benchmark (README) the teddy's theta loss ended at 1.3 and its clean theta median went
from 89 to 6.5 degrees.
"""

from __future__ import annotations

import torch

from drwlc.geometry.viewpoint import PHI_MAX, wrap_theta


def encode(pose: torch.Tensor, gamma_ref: float) -> torch.Tensor:
    """Viewpoints (..., 3) of (theta deg, phi deg, gamma) to pose codes (..., 4)."""
    theta, phi, gamma = pose.unbind(-1)
    t = torch.deg2rad(theta)
    log_gamma = torch.log(gamma.clamp(min=1e-12) / gamma_ref)
    return torch.stack([torch.sin(t), torch.cos(t), phi / PHI_MAX, log_gamma], -1)


def activate(raw: torch.Tensor) -> torch.Tensor:
    """Raw head outputs (..., 4) to pose codes (..., 4): unit (sin, cos), the rest as is.

    phi / 90 and log(gamma / gamma_ref) stay linear so their L1 loss always has a
    gradient; `decode` puts phi into its range.
    """
    sincos = raw[..., :2]
    sincos = sincos / sincos.norm(dim=-1, keepdim=True).clamp(min=1e-6)
    return torch.cat([sincos, raw[..., 2:4]], -1)


def decode(code: torch.Tensor, gamma_ref: float) -> torch.Tensor:
    """Pose codes (..., 4) to viewpoints (..., 3): theta in [0, 360), phi in [0, 90], gamma > 0."""
    theta = wrap_theta(torch.rad2deg(torch.atan2(code[..., 0], code[..., 1])))
    phi = code[..., 2].clamp(0.0, 1.0) * PHI_MAX
    gamma = gamma_ref * torch.exp(code[..., 3])
    return torch.stack([theta, phi, gamma], -1)


def raw_to_pose(raw: torch.Tensor, gamma_ref: float) -> torch.Tensor:
    """Raw head outputs (..., 4) straight to viewpoints (..., 3)."""
    return decode(activate(raw), gamma_ref)


class RegressPose:
    """The regressed code as `DETRDR`'s pose head: `dim` raw numbers, their `losses` and `decode`."""

    dim = 4

    def __init__(self, gamma_ref: float):
        self.gamma_ref = float(gamma_ref)

    def losses(self, raw: torch.Tensor, pose: torch.Tensor) -> dict:
        """raw (n, 4) and true viewpoints (n, 3) -> per-object L1 terms theta, phi, gamma (n,).

        The raw output, not its `activate`d code (whose (sin, cos) is normalised): see the module
        docstring on why the loss must not normalise. phi and gamma are the same in both."""
        err = (raw - encode(pose, self.gamma_ref)).abs()
        return {"theta": err[:, 0] + err[:, 1], "phi": err[:, 2], "gamma": err[:, 3]}

    def decode(self, raw: torch.Tensor) -> torch.Tensor:
        """raw (..., 4) -> viewpoints (..., 3)."""
        return raw_to_pose(raw, self.gamma_ref)
