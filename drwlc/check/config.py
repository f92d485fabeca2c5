"""The `check` section of params.yaml: every knob of the Checking stage, with its range.

The defaults are params.yaml's (tests/test_config.py holds them to it).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

from drwlc.core.config import knob
from drwlc.training.dist import DEVICES

POSE_LOSSES = ("iou", "code", "iou+code")
MASK_METHODS = ("morphology", "alpha")


@dataclass(frozen=True)
class CompositeConfig:
    """Knobs of the composites (the `check.composite` section of params.yaml)."""

    mask: str = knob("morphology", choices=MASK_METHODS)  # morphology (the paper's) or alpha (the render's)
    T_single: float = knob(0.9, 1e-6, 1.0)  # morphology: object = closed gray below T_single x max(gray)
    close_kernel: int = knob(3, 1, 99)      # odd
    objects: list = knob([1, 3], length=2, items=(1, 100))   # pasted objects a composite, [min, max]
    empty: float = knob(0.2, 0.0, 1.0)      # chance a composite has no object (a negative: nothing to find)
    aspect: float = knob(0.3, 0.0, 1.0)     # chance a composite is cut to another shape and letterboxed on white
    # pasted size relative to the render, drawn log-uniformly: from the smallest the tiles of detection
    # hand the network (`evaluate.detection.input_object_px`) to larger than the render
    scale: list = knob([0.4, 1.8], length=2, items=(1e-3, 100.0))
    min_visible: float = knob(0.3, 0.0, 1.0)  # least share of a pasted object left visible to keep its label
    min_pixels: int = knob(12, 0, None)
    background_scale_min: float = knob(0.4, 1e-3, 1.0)  # background crop side relative to the photo's short side
    camera_effects: bool = knob(True)  # learn.augment.effects on each composite: the pasted render is clean
    border: float = knob(0.33, 0.0, 0.9)      # share of a pasted object that may lie outside the image (a side)
    min_background_px: int = knob(16, 1, 4096)  # a background image's short side must be at least this (px)

    def validate(self, where) -> None:
        if self.close_kernel % 2 == 0:
            raise where.error(f".close_kernel={self.close_kernel!r} must be odd")
        if self.objects[0] > self.objects[1] or not all(isinstance(v, int) for v in self.objects):
            raise where.error(f".objects={self.objects!r} must be integers [min, max] with min <= max")
        if self.scale[0] > self.scale[1]:
            raise where.error(f".scale={self.scale!r} has min > max")


@dataclass(frozen=True)
class CheckLossConfig:
    """Weights of the Checking losses (`drwlc.check.criterion`)."""

    iou: float = knob(2.0, 0.0, 1e6)        # the paper's IoU pose loss (Eq. 5)
    code: float = knob(2.0, 0.0, 1e6)       # learn's pose loss of the head (pose_loss code or iou+code)
    gamma: float = knob(2.0, 0.0, 1e6)      # L1 of gamma / gamma_ref
    ce: float = knob(1.0, 0.0, 1e6)
    giou: float = knob(2.0, 0.0, 1e6)
    bbox: float = knob(0.0, 0.0, 1e6)       # the paper trains composites with GIoU and class only
    eos_coef: float = knob(0.1, 0.0, 1.0)
    phi_offset: float = knob(0.0, 0.0, 90.0)  # degrees added to both elevations in Eq. 5 (0: the paper's)


@dataclass(frozen=True)
class CheckConfig:
    seed: int = knob(0, 0, 2**31 - 1)
    device: str = knob("auto", choices=DEVICES)
    threads: int = knob(1, 0, 1024)         # CPU threads a process; 0: torch's default
    prefetch: bool = knob(True)             # the next step's batch drawn on a second thread (`drwlc.training.prefetch`)
    steps: int = knob(800, 1, 10**8)
    R: int = knob(2000, 1, 10**9)           # random viewpoints rendered from the NerfTree over the run (paper: 5000)
    pool_size: int = knob(64, 1, 100000)    # renders held at once; refreshed render_batch at a time
    render_batch: int = knob(16, 1, 4096)   # views rendered a call (batched rendering)
    render_size: int | None = knob(None, 16, 4096)   # px; null: the watch renders' size
    fov_deg: float | None = knob(None, 1.0, 179.0)   # null: the watch renders' field of view
    gamma_range: list = knob([0.85, 1.15], length=2, items=(0.05, 100.0))  # distances, x the rig radius
    pose_batch: int = knob(16, 0, 4096)     # clean renders a step: pose branches (and detection, render_detection)
    composite_batch: int = knob(16, 0, 4096)  # composites a step: detection (and pose, composite_pose)
    pose_augment: bool = knob(True)         # learn's scale / shift / background augmentation on the renders
    lr: float = knob(3e-4, 0.0, 1e6)
    shared_lr_scale: float = knob(0.5, 0.0, 1e3)  # lr multiplier of the shared features (backbone, transformer)
    pose_lr_scale: float = knob(1.0, 0.0, 1e3)    # lr multiplier of the pose head
    lr_min_ratio: float = knob(0.1, 0.0, 1.0)
    warmup_steps: int = knob(20, 0, 10**8)
    weight_decay: float = knob(1e-4, 0.0, 1e6)
    grad_clip: float = knob(0.1, 0.0, 1e6)
    # iou (Eq. 5 on the decoded pose), code (learn's pose loss: L1 of the regressed code) or iou+code
    pose_loss: str = knob("iou", choices=POSE_LOSSES)
    loss: CheckLossConfig = knob(CheckLossConfig())
    render_detection: bool = knob(True)     # clean renders train detection too (false: the paper, composites only)
    composite_pose: bool = knob(True)       # composites train the pose branches too (false: the paper, renders only)
    checkpoint_every: int = knob(100, 1, 10**8)
    log_every: int = knob(10, 1, 10**8)
    composite: CompositeConfig = knob(CompositeConfig())

    # What changes how a run executes, not what it computes (`drwlc.training.checkpoint`).
    # Not `steps`: the schedule and the pool's refresh steps follow it.
    EXECUTION: ClassVar[tuple] = ("device", "threads", "prefetch", "checkpoint_every", "log_every")

    def validate(self, where) -> None:
        lo, hi = self.gamma_range
        if lo > hi:
            raise where.error(f".gamma_range={self.gamma_range!r} has min > max")
        if self.pose_batch == 0 and self.composite_batch == 0:
            raise where.error(": pose_batch and composite_batch are both 0; nothing to train")
        if self.R < self.pool_size:
            raise where.error(f".R={self.R} is smaller than check.pool_size={self.pool_size}")
