"""The `capture` section of params.yaml: the simulated rig or a user's folder, and the rig's radius."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from drwlc.core.config import knob
from drwlc.geometry.symmetry import check_symmetry
from drwlc.sim.effects import CameraEffects

# The demo object (DESIGN.md): pybullet_data's racecar, loaded at the origin.
DEFAULT_OBJECT = "racecar/racecar.urdf"
AUTO = "auto"  # capture.radius: sized to the object (`rig_radius`)


@dataclass(frozen=True)
class CaptureConfig:
    """The `capture` section of params.yaml (defaults: params.yaml's)."""

    # simulate: render the demo object with pybullet's CPU renderer; folder: import a real capture
    source: str = knob("simulate", choices=("simulate", "folder"))
    folder: str = knob("data/capture_in")
    object: str = knob(DEFAULT_OBJECT)       # a URDF inside pybullet_data, or a path
    size: int = knob(128, 16, 2048)          # image width = height in pixels
    fov_deg: float = knob(40.0, 5.0, 120.0)  # horizontal field of view
    # rig radius (camera distance, scene units) in [0.1, 100], or auto: sized to the object (`rig_radius`)
    radius: Any = knob(1.3)
    fill: float = knob(0.6, 0.05, 1.0)       # radius auto: bounding sphere radius / the image's half-width there
    # null, n (n-fold symmetry about the object's up axis, z) or continuous: evaluate also scores theta modulo it
    symmetry: Any = knob(None)
    top_elevation: float = knob(90.0, 60.0, 90.0)  # elevation of the 4-camera top ring
    light_direction: list = knob([0.6, 0.4, 1.0], length=3, items=(-1e6, 1e6))  # world direction toward the light
    heldout_views: int = knob(24, 1, 10000)  # exact renders at poses off the rig, for NeRF quality
    # source folder: share of the capture's frames kept out of nerf_fit, watch and learn (spread over
    # the viewing sphere): real frames with known poses and masks, the `capture_heldout` test sets
    heldout_share: float = knob(0.15, 0.0, 0.5)
    seed: int = knob(0, 0, 2**31 - 1)
    effects: CameraEffects = knob(CameraEffects())  # per-camera imperfections of a real capture

    def validate(self, where) -> None:
        if not np.linalg.norm(self.light_direction) > 0:
            raise where.error(".light_direction must be a non-zero 3-vector")
        r = self.radius
        if r != AUTO and (isinstance(r, bool) or not isinstance(r, (int, float)) or not 0.1 <= r <= 100.0):
            raise where.error(f".radius={r!r} must be a number in [0.1, 100] (scene units) or {AUTO}")
        check_symmetry(self.symmetry, f"{where}.symmetry")

    def lighting(self):
        from drwlc.sim.simulator import Lighting

        return Lighting(direction=tuple(float(v) for v in self.light_direction))

    def rig_radius(self, bounding_radius: float) -> float:
        """The rig radius for an object whose bounding sphere has `bounding_radius`: the number
        given, or with ``radius: auto`` the distance at which that sphere's radius is `fill` of
        the image's half-width (so any object fills a similar share of the image and never
        leaves it; the demo racecar gets 1.31 at the default fill and field of view)."""
        if self.radius != AUTO:
            return float(self.radius)
        return float(bounding_radius / (self.fill * math.tan(math.radians(self.fov_deg) / 2.0)))
