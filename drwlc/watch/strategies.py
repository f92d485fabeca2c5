"""Watching's strategies: the viewpoints the NeRF is rendered from.

Three strategies, all over theta in [0, 360) and phi in [0, 90] at one radius gamma,
with N = 360 / theta_step azimuths and M = 90 / phi_step + 1 elevations (phi inclusive
of 0 and 90), so every strategy yields M x N viewpoints:

* ``loop``: M elevation loops phi = 0, phi_step, ..., 90, each with the N azimuths
  0, theta_step, ..., 360 - theta_step (loop by loop, azimuth fastest);
* ``helix``: one route of M x N points; point k has azimuth (k * theta_step) mod 360
  and elevation 90 * k / (M N - 1), so the azimuth advances by the step at every
  point while the elevation rises evenly from exactly 0 to exactly 90;
* ``random``: M x N viewpoints drawn from a seeded generator. With
  ``random_distribution: angles`` (the default) theta ~ U[0, 360) and phi ~ U[0, 90):
  uniform in the angles, the same ranges as the paper's grids, so views crowd toward
  the pole as the grid strategies' do. ``sphere`` draws sin(phi) ~ U[0, 1), uniform
  over the area of the upper hemisphere of view directions.

The paper's configurations: steps (theta, phi) = (10, 30) -> 144, (5, 30) -> 288,
(10, 15) -> 252, (5, 15) -> 504; and (2, 5) -> 3420.
"""

from __future__ import annotations

import math

import numpy as np

from drwlc.core.errors import InputError

STRATEGIES = ("loop", "helix", "random")
RANDOM_DISTRIBUTIONS = ("angles", "sphere")
DEFAULT_WHERE = "params.yaml: watch"


def is_number(v) -> bool:
    """A finite int or float, not a bool (a params.yaml value that can be a count or an angle)."""
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)


def _steps(total: float, step, name: str, where: str) -> int:
    if not is_number(step) or step <= 0:
        raise InputError(f"{where}.{name}={step!r} must be a positive number of degrees")
    n = total / step
    if abs(n - round(n)) > 1e-9 * max(1.0, n):
        raise InputError(f"{where}.{name}={step!r} must divide {total:g}")
    return int(round(n))


def view_counts(theta_step, phi_step, where: str = DEFAULT_WHERE) -> tuple[int, int]:
    """(N azimuths a loop, M elevations) for the steps; InputError naming a bad step."""
    n = _steps(360.0, theta_step, "theta_step", where)
    m = _steps(90.0, phi_step, "phi_step", where) + 1
    return n, m


def loop_viewpoints(theta_step, phi_step, gamma: float, where: str = DEFAULT_WHERE) -> np.ndarray:
    """M loops of constant elevation, each with N evenly spaced azimuths: (M N, 3)."""
    n, m = view_counts(theta_step, phi_step, where)
    theta = np.arange(n) * (360.0 / n)
    phi = np.arange(m) * (90.0 / (m - 1))
    t, p = np.meshgrid(theta, phi)  # rows: loops (phi), columns: azimuths
    return np.stack([t.ravel(), p.ravel(), np.full(m * n, float(gamma))], 1)


def helix_viewpoints(theta_step, phi_step, gamma: float, where: str = DEFAULT_WHERE) -> np.ndarray:
    """One route of M N points: azimuth + step each point, elevation 0 -> 90 evenly."""
    n, m = view_counts(theta_step, phi_step, where)
    k = np.arange(m * n)
    theta = np.remainder(k * (360.0 / n), 360.0)
    phi = 90.0 * k / (m * n - 1)
    return np.stack([theta, phi, np.full(m * n, float(gamma))], 1)


def random_viewpoints(theta_step, phi_step, gamma: float, seed: int = 0,
                      distribution: str = "angles", where: str = DEFAULT_WHERE) -> np.ndarray:
    """M N seeded random viewpoints, uniform in (theta, phi) or over the hemisphere."""
    n, m = view_counts(theta_step, phi_step, where)
    if distribution not in RANDOM_DISTRIBUTIONS:
        raise InputError(f"{where}.random_distribution={distribution!r} must be one of "
                         f"{', '.join(RANDOM_DISTRIBUTIONS)}")
    rng = np.random.default_rng(seed)
    theta = rng.uniform(0.0, 360.0, m * n)
    u = rng.uniform(0.0, 1.0, m * n)
    phi = 90.0 * u if distribution == "angles" else np.degrees(np.arcsin(u))
    return np.stack([theta, phi, np.full(m * n, float(gamma))], 1)


def watch_viewpoints(strategy: str, theta_step, phi_step, gamma: float, seed: int = 0,
                     random_distribution: str = "angles", where: str = DEFAULT_WHERE) -> np.ndarray:
    """The (M N, 3) viewpoints (theta, phi, gamma) of a strategy; InputError on bad params."""
    if strategy == "loop":
        return loop_viewpoints(theta_step, phi_step, gamma, where)
    if strategy == "helix":
        return helix_viewpoints(theta_step, phi_step, gamma, where)
    if strategy == "random":
        return random_viewpoints(theta_step, phi_step, gamma, seed, random_distribution, where)
    raise InputError(f"{where}.strategy={strategy!r} must be one of {', '.join(STRATEGIES)}")
