"""The `crop_pose` section of params.yaml: the crop pose model (CoordNet) and PnP on its output.

The defaults are params.yaml's (tests/test_config.py holds them to it).
"""

from __future__ import annotations

from dataclasses import dataclass

from drwlc.core.config import knob


@dataclass(frozen=True)
class CropPoseConfig:
    seed: int = knob(0, 0, None)
    threads: int = knob(1, 1, 64)             # torch threads while training (one: check runs beside it)
    size: int = knob(64, 16, 256)             # the crop's side, px (the output grid is half of it)
    margin: float = knob(0.15, 0.0, 1.0)      # the crop: the box's larger side grown by this share on each side
    channels: list = knob([16, 32, 64, 128], items=(4, 512))  # CoordNet's widths, a resolution halving each
    # Training crops (drwlc.croppose.views): NerfTree renders at random viewpoints (uniform over the
    # upper hemisphere), distances (log-uniform, share of the rig radius), camera roll and fields of
    # view, the object anywhere in the image, the box jittered as a detector's err.
    views: int = knob(4000, 16, 10**6)        # rendered training crops
    render_batch: int = knob(200, 1, 10**4)   # crops a renderer call
    gamma_range: list = knob([0.7, 3.0], length=2, items=(0.05, 100.0))
    roll_deg: float = knob(45.0, 0.0, 180.0)  # camera roll in +- this
    fov_range: list = knob([40.0, 75.0], length=2, items=(1.0, 150.0))  # the image's horizontal field of view, deg
    box_shift: float = knob(0.05, 0.0, 1.0)   # box centre error, share of its side (normal sigma)
    box_scale: float = knob(0.08, 0.0, 1.0)   # box side error (log-normal sigma)
    # Each step composites the crops anew (drwlc.croppose.augment): a background (a photo of the
    # backgrounds stage, or a procedural texture), occluders, light and camera noise.
    procedural: float = knob(0.2, 0.0, 1.0)   # chance the background is a procedural texture
    occluder: float = knob(0.4, 0.0, 1.0)     # chance of an occluder over the object
    light: float = knob(0.3, 0.0, 1.0)        # the object's colour jitter strength (brightness ... hue)
    shade: float = knob(0.5, 0.0, 2.0)        # a light from one side: gain 1 +- shade across the object
    shadow: float = knob(0.4, 0.0, 1.0)       # chance of a soft shadow over part of the crop, object included
    noise: float = knob(0.03, 0.0, 0.5)       # camera noise std in [0, noise] of full scale
    steps: int = knob(1500, 1, 10**7)
    batch_size: int = knob(32, 1, 4096)
    lr: float = knob(0.002, 0.0, 1.0)
    lr_min_ratio: float = knob(0.05, 0.0, 1.0)
    warmup_steps: int = knob(50, 0, None)
    weight_decay: float = knob(0.0001, 0.0, 1.0)
    w_mask: float = knob(1.0, 0.0, 1e6)       # loss weights: the visible mask (BCE), the coordinates (L1)
    w_coords: float = knob(3.0, 0.0, 1e6)
    heldout: int = knob(200, 0, 10**5)        # synthetic held-out crops the stage's metrics are measured on
    log_every: int = knob(25, 1, None)
    # PnP (drwlc.croppose.pnp): OpenCV's RANSAC on the cells whose visible probability exceeds
    # `min_confidence`, inliers within `ransac_px` output cells of their reprojection.
    min_confidence: float = knob(0.5, 0.0, 1.0)
    ransac_px: float = knob(1.5, 0.01, 100.0)
    ransac_iterations: int = knob(150, 1, 10**5)
    min_points: int = knob(12, 4, 10**5)

    def validate(self, where) -> None:
        if self.size % 2 ** len(self.channels):
            raise where.error(f".size={self.size} must be a multiple of 2^len(channels) = {2 ** len(self.channels)}")
        if not self.gamma_range[0] <= self.gamma_range[1]:
            raise where.error(f".gamma_range={self.gamma_range!r} must be [low, high] with low <= high")
        if not self.fov_range[0] <= self.fov_range[1]:
            raise where.error(f".fov_range={self.fov_range!r} must be [low, high] with low <= high")
