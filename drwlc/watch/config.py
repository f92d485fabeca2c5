"""The `watch` section of params.yaml: the strategy, its steps and the render camera."""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from drwlc.core.config import knob
from drwlc.core.errors import InputError
from drwlc.watch.strategies import (
    DEFAULT_WHERE,
    RANDOM_DISTRIBUTIONS,
    STRATEGIES,
    is_number,
    view_counts,
    watch_viewpoints,
)


@dataclass(frozen=True)
class WatchConfig:
    """Watching: the viewpoints a strategy picks (the paper's loops by default), rendered by the NerfTree."""

    strategy: str = knob("loop", choices=STRATEGIES,
                         help="loop: theta x phi grid (the paper's loops); helix: one spiral; random: uniform draws")
    # `view_counts` checks that the steps divide 360 / 90.
    theta_step: object = knob(2, help="degrees between views in azimuth (divides 360); 2 and 5: the paper's "
                                        "Table 2, 3420 views")
    phi_step: object = knob(5, help="degrees between loops in elevation (divides 90)")
    gamma: float | None = knob(None, 1e-6, 1e6, help="camera distance, scene units; null: the rig radius")
    fov_deg: float | None = knob(None, 1e-3, 179.999, help="the renders' field of view, degrees; null: the rig's")
    size: int = knob(128, 8, 4096, help="render side, px")
    batch_size: int = knob(8, 1, None, help="views a renderer call")
    random_distribution: str = knob("angles", choices=RANDOM_DISTRIBUTIONS,
                                    help="random: uniform in (theta, phi) (angles) or over the hemisphere (sphere)")
    seed: int = knob(0, 0, 2**31 - 1, help="random: seed of the draws")

    def validate(self, where) -> None:
        view_counts(self.theta_step, self.phi_step, str(where))

    def resolve(self, rig_radius: float | None, rig_fov_deg: float | None,
                where: str = DEFAULT_WHERE) -> "WatchConfig":
        """A copy with gamma and fov_deg filled from the rig where they are null."""
        gamma = self.gamma if self.gamma is not None else rig_radius
        fov = self.fov_deg if self.fov_deg is not None else rig_fov_deg
        if gamma is None:
            raise InputError(f"{where}.gamma is null and no rig radius is known: set watch.gamma")
        if fov is None:
            raise InputError(f"{where}.fov_deg is null and no rig field of view is known: set watch.fov_deg")
        check_render_args(self.size, fov, self.batch_size, where)
        return replace(self, gamma=float(gamma), fov_deg=float(fov))

    def viewpoints(self) -> np.ndarray:
        if self.gamma is None:
            raise InputError("watch.gamma is unresolved: call WatchConfig.resolve first")
        return watch_viewpoints(self.strategy, self.theta_step, self.phi_step, self.gamma,
                                seed=self.seed, random_distribution=self.random_distribution)


def check_render_args(size, fov_deg, batch_size, where: str = DEFAULT_WHERE) -> None:
    if isinstance(size, bool) or not isinstance(size, int) or not 8 <= size <= 4096:
        raise InputError(f"{where}.size={size!r} must be an integer number of pixels in [8, 4096]")
    if not is_number(fov_deg) or not 0 < fov_deg < 180:
        raise InputError(f"{where}.fov_deg={fov_deg!r} must be degrees in (0, 180)")
    if isinstance(batch_size, bool) or not isinstance(batch_size, int) or batch_size < 1:
        raise InputError(f"{where}.batch_size={batch_size!r} must be a positive integer")
