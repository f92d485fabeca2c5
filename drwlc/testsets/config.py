"""The `testsets` section of params.yaml: the test sets with exact ground truth."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from drwlc.core.config import knob
from drwlc.sim.effects import CameraEffects


@dataclass(frozen=True)
class TestsetsConfig:
    """The test sets of the true object with exact ground truth, on random streams no training input
    draws from. scenes and shadows share their generator with Checking's backgrounds (in-house);
    photos, rooms_heldout and photos_scales share no source with any training input."""

    __test__ = False  # pytest: not a test class despite its name

    clean_count: int = knob(500, 1, 100000, help="the object alone on white")
    scenes_count: int = knob(300, 1, 100000, help="cluttered rooms")
    shadows_count: int = knob(200, 0, 100000, help="harsh light, patterned floors, the object anywhere (0: none)")
    photos_count: int = knob(200, 0, 100000, help="the object on scikit-image's photographs, evaluation only (0: none)")
    rooms_heldout_count: int = knob(200, 0, 100000, help="rooms of the evaluation assets (0: none)")
    photos_scales_count: int = knob(200, 0, 100000, help="the object at any distance and place in 640x480 / 320x240 "
                                                         "photographs (0: none)")
    scales_gamma_range: list = knob([0.7, 5.0], length=2, items=(0.1, 100.0), fixed=True,
                                    help="photos_scales: camera distance, share of the rig radius (log-uniform)")
    scales_fov_range: list = knob([50.0, 75.0], length=2, items=(5.0, 120.0), fixed=True,
                                  help="photos_scales: the cameras' horizontal fields of view, degrees")
    simulated: Any = knob("auto", help="auto: simulated sets for a simulated capture only; true: capture.object is "
                                       "the captured object")
    size: int = knob(128, 16, 2048, help="image side of the square sets, px")
    gamma_range: list = knob([0.85, 1.15], length=2, items=(1e-3, 100.0), fixed=True,
                             help="camera distance as a share of the rig radius")
    min_visible: float = knob(0.4, 0.0, 1.0, help="least visible share of an occluded object", fixed=True)
    seed: int = knob(1000, 0, 2**31 - 1, help="seed of the sets' random streams")
    bop: bool = knob(True, help="also each set in BOP layout (<set>/bop) and the object's model (models/, mm)")
    effects: CameraEffects = knob(CameraEffects(exposure_jitter=0.08, white_balance_jitter=0.04, noise_std=0.012,
                                                blur_sigma=0.5), help="camera imperfections on each image", fixed=True)

    def validate(self, where) -> None:
        for name in ("gamma_range", "scales_gamma_range", "scales_fov_range"):
            if getattr(self, name)[0] > getattr(self, name)[1]:
                raise where.error(f".{name}={getattr(self, name)!r} has min > max")
        if self.simulated not in ("auto", True, False):
            raise where.error(f".simulated={self.simulated!r} must be auto, true or false")
