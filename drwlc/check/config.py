"""The `check` section of params.yaml: every knob of the Checking stage, with its range.

The defaults are params.yaml's (tests/test_config.py holds them to it).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

from drwlc.check.composite import CompositeConfig
from drwlc.config import knob
from drwlc.training.dist import DEVICES

POSE_LOSSES = ("iou", "code", "iou+code")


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
    # iou (Eq. 5 on the decoded pose), code (learn's pose loss of the model's head: L1 of the regressed
    # code, or the bins' cross-entropy on the rendered viewpoint's bins) or iou+code (with the bins
    # head: Eq. 5 alone reaches only the offsets of the best bins, not the classifier)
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
