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
