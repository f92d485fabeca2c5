"""The `check` section of params.yaml: every setting of the Checking stage, declared once."""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

from drwlc.core.config import knob
from drwlc.training.dist import DEVICES

MASK_METHODS = ("morphology", "alpha")


@dataclass(frozen=True)
class CompositeConfig:
    """The composites: rendered objects cut out and pasted into the background photographs."""

    mask: str = knob("morphology", choices=MASK_METHODS, help="the cut-out: morphology AND Rect (the paper) or alpha")
    T_single: float = knob(0.9, 1e-6, 1.0, help="morphology: object = closed gray below T_single x max(gray)",
                           fixed=True)
    close_kernel: int = knob(3, 1, 99, help="morphology: the close kernel, px, odd", fixed=True)
    objects: list = knob([1, 3], length=2, items=(1, 100), help="pasted objects a composite [min, max]")
    empty: float = knob(0.2, 0.0, 1.0, help="chance a composite has no object: a negative")
    aspect: float = knob(0.3, 0.0, 1.0,
                         help="chance a composite is cut to an aspect in [1/2, 2] and letterboxed on white")
    # from the smallest the tiles of detection hand the network (`evaluate.detection.input_object_px`)
    # to larger than the render
    scale: list = knob([0.4, 1.8], length=2, items=(1e-3, 100.0), help="pasted size, share of the render (log-uniform)")
    min_visible: float = knob(0.3, 0.0, 1.0, help="least visible share of a pasted object to keep its label")
    min_pixels: int = knob(12, 0, None, help="least visible pixels of a pasted object to keep its label", fixed=True)
    background_scale_min: float = knob(0.4, 1e-3, 1.0, fixed=True,
                                       help="background crop side, share of the photo's short side (0, 1]")
    camera_effects: bool = knob(True, help="learn.augment.effects on each composite")
    border: float = knob(0.33, 0.0, 0.9, help="share of a pasted object that may lie outside the image, a side")
    min_background_px: int = knob(16, 1, 4096, help="a background photo's short side at least this, px",
                                  fixed=True)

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

    iou: float = knob(2.0, 0.0, 1e6, help="the paper's IoU pose loss (Eq. 5)")
    gamma: float = knob(2.0, 0.0, 1e6, help="L1 of gamma / gamma_ref")
    ce: float = knob(1.0, 0.0, 1e6, help="class cross-entropy")
    giou: float = knob(2.0, 0.0, 1e6, help="box generalised IoU")
    bbox: float = knob(0.0, 0.0, 1e6, help="the paper trains composites with GIoU and class only")
    eos_coef: float = knob(0.1, 0.0, 1.0, help="weight of the \"no object\" class")
    phi_offset: float = knob(0.0, 0.0, 90.0, help="degrees added to both elevations in Eq. 5 (0: the paper's)",
                              fixed=True)


@dataclass(frozen=True)
class CheckConfig:
    """Checking: DETR-DR fine-tuned with the frozen NerfTree (clean renders train pose) and the
    backgrounds (composites train detection)."""

    seed: int = knob(0, 0, 2**31 - 1, help="seed of the viewpoints, batches and composites")
    device: str = knob("auto", choices=DEVICES, help="auto | cpu | cuda")
    steps: int = knob(800, 1, 10**8, help="optimizer steps")
    R: int = knob(2000, 1, 10**9, help="random NerfTree viewpoints rendered over the run (the paper: 5000)")
    pool_size: int = knob(64, 1, 100000, help="renders held at once")
    render_batch: int = knob(16, 1, 4096, help="views a render call")
    render_size: int | None = knob(None, 16, 4096, help="render side, px; null: the watch renders'")
    fov_deg: float | None = knob(None, 1.0, 179.0, help="field of view, degrees; null: the watch renders'")
    gamma_range: list = knob([0.85, 1.15], length=2, items=(0.05, 100.0),
                             help="render distances, share of the rig radius")
    pose_batch: int = knob(16, 0, 4096, help="clean renders a step (pose, and detection with render_detection)")
    composite_batch: int = knob(16, 0, 4096, help="composites a step (detection, and pose with composite_pose)")
    pose_augment: bool = knob(True, help="learn's augmentation on the clean renders")
    lr: float = knob(3e-4, 0.0, 1e6, help="AdamW's peak learning rate")
    shared_lr_scale: float = knob(0.5, 0.0, 1e3, fixed=True,
                                  help="lr multiplier of the shared features (backbone, transformer)")
    pose_lr_scale: float = knob(1.0, 0.0, 1e3, help="lr multiplier of the pose head", fixed=True)
    lr_min_ratio: float = knob(0.1, 0.0, 1.0, help="final learning rate as a share of lr (cosine)")
    warmup_steps: int = knob(20, 0, 10**8, help="linear warm-up steps")
    weight_decay: float = knob(1e-4, 0.0, 1e6, help="AdamW's weight decay")
    grad_clip: float = knob(0.1, 0.0, 1e6, help="gradient norm (0: none)")
    loss: CheckLossConfig = knob(CheckLossConfig(), help="weights of the loss terms")
    render_detection: bool = knob(True, help="clean renders train detection too (false: the paper, composites only)")
    composite_pose: bool = knob(True, help="composites train pose too (false: the paper, renders only)")
    checkpoint_every: int = knob(100, 1, 10**8, help="steps between resumable checkpoints (.cache/check)")
    log_every: int = knob(10, 1, 10**8, help="steps between curve points")
    composite: CompositeConfig = knob(CompositeConfig(), help="the composites")

    # What changes how a run executes, not what it computes (`drwlc.training.checkpoint`).
    # Not `steps`: the schedule and the pool's refresh steps follow it.
    EXECUTION: ClassVar[tuple] = ("device", "checkpoint_every", "log_every")

    def validate(self, where) -> None:
        lo, hi = self.gamma_range
        if lo > hi:
            raise where.error(f".gamma_range={self.gamma_range!r} has min > max")
        if self.pose_batch == 0 and self.composite_batch == 0:
            raise where.error(": pose_batch and composite_batch are both 0; nothing to train")
        if self.R < self.pool_size:
            raise where.error(f".R={self.R} is smaller than check.pool_size={self.pool_size}")
