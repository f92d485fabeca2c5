"""The `testsets` section of params.yaml."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from drwlc.core.config import knob
from drwlc.sim.effects import CameraEffects


@dataclass(frozen=True)
class TestsetsConfig:
    """The `testsets` section of params.yaml (defaults: params.yaml's)."""

    __test__ = False  # pytest: not a test class despite its name

    clean_count: int = knob(500, 1, 100000)
    scenes_count: int = knob(300, 1, 100000)
    shadows_count: int = knob(200, 0, 100000)  # the harsh-light set (0: none)
    photos_count: int = knob(200, 0, 100000)   # held-out: the object on scikit-image's photographs (0: none)
    rooms_heldout_count: int = knob(200, 0, 100000)  # held-out: rooms of the evaluation assets (0: none)
    # held-out: the object at any distance and place in 640x480 / 320x240 photographs (0: none)
    photos_scales_count: int = knob(200, 0, 100000)
    scales_gamma_range: list = knob([0.7, 5.0], length=2, items=(0.1, 100.0))  # its distances / the rig radius
    scales_fov_range: list = knob([50.0, 75.0], length=2, items=(5.0, 120.0))  # its cameras' fields of view
    # auto: the simulated sets for a simulated capture only; true: a folder capture of capture.object
    simulated: Any = knob("auto")
    size: int = knob(128, 16, 2048)
    gamma_range: list = knob([0.85, 1.15], length=2, items=(1e-3, 100.0))  # camera distance / capture.radius
    min_visible: float = knob(0.4, 0.0, 1.0)  # scenes: least visible share of the object when occluded
    seed: int = knob(1000, 0, 2**31 - 1)
    bop: bool = knob(True)  # also write each set in BOP layout (<set>/bop) and the model (models/)
    effects: CameraEffects = knob(CameraEffects(exposure_jitter=0.08, white_balance_jitter=0.04, noise_std=0.012,
                                                blur_sigma=0.5))

    def validate(self, where) -> None:
        for name in ("gamma_range", "scales_gamma_range", "scales_fov_range"):
            if getattr(self, name)[0] > getattr(self, name)[1]:
                raise where.error(f".{name}={getattr(self, name)!r} has min > max")
        if self.simulated not in ("auto", True, False):
            raise where.error(f".simulated={self.simulated!r} must be auto, true or false")
