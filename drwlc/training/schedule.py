"""The learning-rate schedule every training loop uses: linear warm-up, then decay to a floor.

Over `warmup_steps` the rate rises linearly (base x (step + 1) / warmup_steps), then falls
to base x `min_ratio` at the last step, along a half cosine (learn, check) or exponentially
(nerf_fit: base x min_ratio ^ (step / steps), the E-NeRF fit's decay).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

SHAPES = ("cosine", "exponential")


@dataclass(frozen=True)
class Schedule:
    steps: int                # the run's length: the floor is reached here
    warmup_steps: int = 0
    min_ratio: float = 0.0    # the floor, as a fraction of the base rate
    shape: str = "cosine"     # cosine | exponential

    def __post_init__(self):
        if self.shape not in SHAPES:
            raise ValueError(f"schedule shape {self.shape!r} must be one of {', '.join(SHAPES)}")

    def rate(self, base: float, step: int) -> float:
        """The learning rate before step `step` (0-based) for a base rate."""
        if step < self.warmup_steps:
            return base * (step + 1) / self.warmup_steps
        if self.shape == "exponential":
            return base * self.min_ratio ** (step / max(1, self.steps))
        t = min(1.0, (step - self.warmup_steps) / max(1, self.steps - self.warmup_steps))
        floor = base * self.min_ratio
        return floor + (base - floor) * 0.5 * (1.0 + math.cos(math.pi * t))

    def apply(self, optimizer, base_rates, step: int) -> float:
        """Set each parameter group's rate from its base rate; returns the first group's."""
        for group, base in zip(optimizer.param_groups, base_rates):
            group["lr"] = self.rate(base, step)
        return optimizer.param_groups[0]["lr"]


def steps_for_epochs(epochs: float, n_items: int, batch_size: int) -> int:
    """Optimizer steps that show `batch_size`-item batches `epochs` x `n_items` items in all:
    ceil(epochs x n_items / batch_size), at least 1.

    A pass over the data is counted in items seen, not in sampler epochs: the batches drop an
    epoch's remainder, so 200 epochs of 144 images at batch 32 is 900 steps (28 800 images),
    not 200 x 4. The quotient is rounded to 9 decimals first so that float noise in an exact
    product (2.2 x 100 / 4 = 55.00000000000001) does not add a step.
    """
    if epochs <= 0 or n_items < 1 or batch_size < 1:
        raise ValueError(f"steps_for_epochs: epochs={epochs}, n_items={n_items}, batch_size={batch_size} "
                         "must all be positive")
    return max(1, math.ceil(round(epochs * n_items / batch_size, 9)))


def ramp_to_one(step: int, steps: int, start: float, share: float) -> float:
    """A factor before step `step` (0-based) of `steps` that rises linearly from `start` at
    step 0 to 1 at the `share` of the steps and stays there (`start` throughout when `share`
    is 0)."""
    if share <= 0:
        return start
    return start + (1.0 - start) * min(1.0, step / (share * steps))


def released_ramp(step: int, steps: int, start: float, share: float, released_at: int | None) -> float:
    """`ramp_to_one` counted from the step `released_at` a gate opened: `start` while it is
    closed (None), then rising to 1 over the `share` of `steps` (at once when `share` is 0)."""
    if released_at is None:
        return start
    if share <= 0:
        return 1.0
    return ramp_to_one(step - released_at, steps, start, share)
