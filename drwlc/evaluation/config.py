"""The `evaluate` section of params.yaml, and the sets evaluate knows."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from drwlc.core.config import knob
from drwlc.detr.inference import DEFAULT_TOP_K
from drwlc.detr.multiscale import MultiScaleConfig

SETS = ("paper", "clean", "scenes", "shadows", "photos", "rooms_heldout", "photos_rolled", "rooms_heldout_rolled",
        "photos_scales", "capture_heldout", "capture_composite")
# The rolled variants evaluate derives from a test set (`drwlc.testsets.rolled`): {name: the set rolled}.
ROLLED_SETS = {"photos_rolled": "photos", "rooms_heldout_rolled": "rooms_heldout"}


@dataclass(frozen=True)
class EvaluateConfig:
    """The `evaluate` section of params.yaml (defaults: params.yaml's)."""

    paper_count: int = knob(300, 0, 10**6)   # NerfTree views of the paper protocol (the paper: 1800 and 5400)
    paper_seed: int = knob(5000, 0, 2**31 - 1)
    sets: list = knob(list(SETS))            # which of SETS, those the testsets stage made
    roll_deg: float = knob(45.0, 0.0, 180.0)  # the rolled sets: camera roll in U[-roll_deg, roll_deg]
    score_threshold: float = knob(0.05, 0.0, 1.0)
    top_k: int = knob(DEFAULT_TOP_K, 1, 1000)  # one object to find: the best query an image (as `drwlc detect`)
    figure_count: int = knob(12, 1, 200)
    bootstrap: int = knob(1000, 0, 10**6)    # resamples of a set's images for the 95% intervals (0: none)
    threads: int = knob(1, 1, 256)           # torch threads: a second one spins when the cores are shared
    workers: int = knob(2, 1, 64)            # processes detecting and scoring (each model on each set at once)
    refine_model: str | None = knob("check")  # the model refined by render-and-compare (`refined`); null: none
    # your own test images: all, or a list of the folders under data/extra_sets (COCO or BOP, drwlc.formats.user_sets)
    extra_sets: Any = knob("all")
    detection: MultiScaleConfig = knob(MultiScaleConfig())  # detection at the image's own resolution

    def validate(self, where) -> None:
        if not self.sets or any(s not in SETS for s in self.sets):
            raise where.error(f".sets={self.sets!r} must be a non-empty list of {', '.join(SETS)}")
        names = self.extra_sets
        if names != "all" and (not isinstance(names, list) or not all(isinstance(n, str) and n for n in names)
                               or set(names) & set(SETS)):
            raise where.error(f".extra_sets={names!r} must be all or a list of folder names under data/extra_sets "
                              f"other than the built-in sets' names")
