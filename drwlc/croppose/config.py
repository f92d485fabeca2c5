"""The `crop_pose` section of params.yaml: the crop pose model (CoordNet) and PnP on its output."""

from __future__ import annotations

from dataclasses import dataclass

from drwlc.core.config import knob


@dataclass(frozen=True)
class CropPoseConfig:
    """The crop pose model (`drwlc.croppose`): CoordNet from a detection's crop to the visible mask and
    dense object coordinates, trained on NerfTree renders; PnP-RANSAC on its output gives R, t with roll."""

    seed: int = knob(0, 0, None, help="seed of the training crops, their composites and the initialisation")
    size: int = knob(64, 16, 256, help="the crop's side, px (the output grid is half); a multiple of 2^len(channels)")
    margin: float = knob(0.15, 0.0, 1.0, help="the crop: the box's larger side grown by this share on each side")
    channels: list = knob([16, 32, 64, 128], items=(4, 512), help="CoordNet's widths, a resolution halving each")
    # Training crops (drwlc.croppose.views): NerfTree renders at random viewpoints (uniform over the
    # upper hemisphere), distances (log-uniform, share of the rig radius), camera roll and fields of
    # view, the object anywhere in the image, the box jittered as a detector's err.
    views: int = knob(4000, 16, 10**6, help="NerfTree crops rendered for training")
    render_batch: int = knob(200, 1, 10**4, help="crops a renderer call")
    gamma_range: list = knob([0.7, 3.0], length=2, items=(0.05, 100.0),
                             help="camera distance, share of the rig radius (log-uniform)")
    roll_deg: float = knob(45.0, 0.0, 180.0, help="camera roll in +- this, degrees")
    fov_range: list = knob([40.0, 75.0], length=2, items=(1.0, 150.0),
                           help="the image's horizontal field of view, degrees")
    box_shift: float = knob(0.05, 0.0, 1.0, fixed=True, help="box centre error, share of its side (normal sigma)")
    box_scale: float = knob(0.08, 0.0, 1.0, fixed=True, help="box side error (log-normal sigma)")
    # Each step composites the crops anew (drwlc.croppose.augment): a background (a photo of the
    # backgrounds stage, or a procedural texture), occluders, light and camera noise.
    procedural: float = knob(0.2, 0.0, 1.0,
 fixed=True,
                             help="chance a crop's background is a procedural texture (else a backgrounds photo)")
    occluder: float = knob(0.4, 0.0, 1.0, fixed=True, help="chance of an occluder over the object")
    light: float = knob(0.3, 0.0, 1.0, fixed=True, help="the object's colour jitter strength")
    shade: float = knob(0.5, 0.0, 2.0, fixed=True, help="a light from one side: gain 1 +- shade across the object")
    shadow: float = knob(0.4, 0.0, 1.0, fixed=True,
                                        help="chance of a soft shadow over part of the crop, object included")
    noise: float = knob(0.03, 0.0, 0.5, fixed=True, help="camera noise std in [0, noise] of full scale")
    steps: int = knob(1500, 1, 10**7, help="optimizer steps")
    batch_size: int = knob(32, 1, 4096, help="crops a step")
    lr: float = knob(0.002, 0.0, 1.0, help="AdamW's peak learning rate")
    lr_min_ratio: float = knob(0.05, 0.0, 1.0, help="final learning rate as a share of lr (cosine)", fixed=True)
    warmup_steps: int = knob(50, 0, None, help="linear warm-up steps")
    weight_decay: float = knob(0.0001, 0.0, 1.0, help="AdamW's weight decay", fixed=True)
    w_mask: float = knob(1.0, 0.0, 1e6, fixed=True, help="loss weight of the visible mask (BCE)")
    w_coords: float = knob(3.0, 0.0, 1e6,
 fixed=True,
                           help="loss weight of the object coordinates (L1, least over the symmetry's turns)")
    heldout: int = knob(200, 0, 10**5, help="synthetic held-out crops the stage's metrics are measured on")
    log_every: int = knob(25, 1, None, help="steps between curve points")
    # PnP (drwlc.croppose.pnp): OpenCV's RANSAC on the cells whose visible probability exceeds
    # `min_confidence`, inliers within `ransac_px` output cells of their reprojection.
    min_confidence: float = knob(0.5, 0.0, 1.0, fixed=True,
                                                help="PnP on the cells whose visible probability exceeds this")
    ransac_px: float = knob(1.5, 0.01, 100.0, fixed=True, help="RANSAC inlier threshold, output cells")
    ransac_iterations: int = knob(150, 1, 10**5, help="RANSAC iterations", fixed=True)
    min_points: int = knob(12, 4, 10**5, fixed=True, help="fewer confident cells: no crop pose")

    def validate(self, where) -> None:
        if self.size % 2 ** len(self.channels):
            raise where.error(f".size={self.size} must be a multiple of 2^len(channels) = {2 ** len(self.channels)}")
        if not self.gamma_range[0] <= self.gamma_range[1]:
            raise where.error(f".gamma_range={self.gamma_range!r} must be [low, high] with low <= high")
        if not self.fov_range[0] <= self.fov_range[1]:
            raise where.error(f".fov_range={self.fov_range!r} must be [low, high] with low <= high")
