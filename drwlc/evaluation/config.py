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
    """The evaluation: the paper's protocol and the test sets, every model detected on each
    (paper_set, detect), the refined pose (refine), scored (evaluate)."""

    paper_count: int = knob(300, 0, 10**6, help="NerfTree views of the paper protocol (the paper: 1800 and 5400)")
    paper_seed: int = knob(5000, 0, 2**31 - 1, help="seed of the paper protocol's views", fixed=True)
    sets: list = knob(list(SETS), help="which of SETS, those the testsets stage made")
    roll_deg: float = knob(45.0, 0.0, 180.0, fixed=True, help="photos_rolled, rooms_heldout_rolled: those sets "
                                                              "with the camera rolled in +- this, degrees")
    score_threshold: float = knob(0.05, 0.0, 1.0, help="detections scored below this are dropped")
    top_k: int = knob(DEFAULT_TOP_K, 1, 1000, help="detections kept an image: one object to find")
    figure_count: int = knob(12, 1, 200, help="images in reports/evaluate/scenes.png")
    bootstrap: int = knob(1000, 0, 10**6,
                          help="resamples of a set's images: each headline number's 95% interval (0: none)")
    refine_model: str | None = knob("check", help="the model refined by render-and-compare into `refined` (null: none)")
    extra_sets: Any = knob("all", help="your own test images: all, or folder names under data/extra_sets (COCO or BOP)")
    detection: MultiScaleConfig = knob(MultiScaleConfig(),
                                       help="an image of any size: the whole of it, then tiles, merged "
                                            "(drwlc/detr/multiscale.py)")

    def validate(self, where) -> None:
        if not self.sets or any(s not in SETS for s in self.sets):
            raise where.error(f".sets={self.sets!r} must be a non-empty list of {', '.join(SETS)}")
        names = self.extra_sets
        if names != "all" and (not isinstance(names, list) or not all(isinstance(n, str) and n for n in names)
                               or set(names) & set(SETS)):
            raise where.error(f".extra_sets={names!r} must be all or a list of folder names under data/extra_sets "
                              f"other than the built-in sets' names")
