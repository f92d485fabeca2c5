"""One optimiser step, guarded: nothing is updated when the loss or the gradient is not finite."""

from __future__ import annotations

import math

import torch

from drwlc.core.errors import InputError


class NonFiniteLossError(InputError):
    """The loss or the gradient became NaN or infinite; nothing was updated or written."""


def optimiser_step(loss: torch.Tensor, optimizer, params, grad_clip: float, terms: dict[str, float],
                   stage: str, step: int, after: str) -> None:
    """Backward `loss`, clip the gradient norm to `grad_clip` (0: no clipping), step.

    `terms` are the loss terms as logged (process means); when one of them or the gradient
    norm is not finite, NonFiniteLossError ("<stage>: loss is not finite at step <step>
    (<terms>); <after>") is raised before anything is updated.
    """
    bad = ", ".join(f"{k}={v:.4g}" for k, v in terms.items() if not math.isfinite(v))
    if bad:
        raise NonFiniteLossError(f"{stage}: loss is not finite at step {step} ({bad}); {after}")
    optimizer.zero_grad(set_to_none=True)
    loss.backward()
    params = [p for p in params if p.grad is not None]
    norm = torch.nn.utils.clip_grad_norm_(params, grad_clip if grad_clip > 0 else float("inf"))
    if not torch.isfinite(norm):
        raise NonFiniteLossError(f"{stage}: gradient is not finite at step {step}; {after}")
    optimizer.step()
