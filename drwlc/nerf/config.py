"""The `nerf_fit` section of params.yaml: every knob of the fit, with its range.

The defaults are params.yaml's (tests/test_config.py holds them to it).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

from drwlc.core.config import knob


@dataclass(frozen=True)
class NerfFitConfig:
    seed: int = knob(0, 0, 2**31 - 1)
    device: str = knob("cpu", choices=("auto", "cpu", "cuda"))  # this build fits on the CPU
    # capture checks
    min_frames: int = knob(8, 1, 100000)
    centre_tolerance: float = knob(0.1, 0.0, 10.0)  # optical axes may miss the common centre by this x distance
    # scene box and silhouette prior
    aabb: object = knob("auto")       # "auto" (visual hull) or [[xmin, ymin, zmin], [xmax, ymax, zmax]]
    aabb_margin: float = knob(0.02, 0.0, 100.0)  # added around the hull's box (reference-rig units,
                                                 # `train.scene_scale`)
    hull: bool = knob(True)           # restrict occupancy to the silhouettes' visual hull
    hull_threshold: float = knob(0.08, 0.0, 1.0)  # colour distance from the backdrop that is foreground
    hull_dilate_px: int = knob(2, 0, 64)          # grow silhouettes by this many pixels
    hull_min_background_views: int = knob(3, 1, 100000)  # a voxel is empty if this many views see backdrop through it
    # field (network)
    grid_levels: list[int] = knob([16, 32, 64, 128], items=(2, 2048))  # cells on the longest axis
    grid_features: int = knob(4, 1, 64)
    hidden: int = knob(64, 4, 1024)
    # sampling
    coarse_res: int = knob(64, 4, 1024)        # occupancy / NerfTree coarse voxels on the longest box axis
    coarse_step: float = knob(1.0, 0.05, 10.0)  # coarse step along a ray, in coarse voxels
    pivot_threshold: float = knob(0.001, 0.0, 1.0)  # coarse weight that makes an interval a pivot
    fine_per_pivot: int = knob(4, 1, 64)       # fine samples in each pivot interval
    pivot_dilate: int = knob(1, 0, 8)          # neighbouring intervals refined on each side of a pivot
    max_pivots: int = knob(3, 0, 1024)         # at most this many pivots a ray (the heaviest); 0: no limit
    near: float = knob(0.05, 0.0, 1e6)         # nothing nearer a camera (reference-rig units, `train.scene_scale`)
    # occupancy grid updates
    occupancy_momentum: float = knob(0.95, 0.0, 1.0)
    occupancy_threshold: float = knob(0.01, 1e-6, 0.99)  # opacity of one coarse step that marks a voxel occupied
    occupancy_interval: int = knob(16, 1, 1000000)      # steps between updates
    bounds_every: int = knob(4, 1, 1000000)    # refresh the training rays' depth bounds every this many updates
    # training
    steps: int = knob(1000, 0, 10000000)
    batch_rays: int = knob(4096, 16, 10000000)
    lr_grid: float = knob(0.03, 0.0, 10.0)
    lr_mlp: float = knob(0.01, 0.0, 10.0)
    lr_min_ratio: float = knob(0.1, 0.0, 1.0)  # exponential decay to lr x lr_min_ratio at the last step
    appearance: bool = knob(True)              # per-image colour gains (exposure / white balance)
    log_every: int = knob(25, 1, 1000000)
    checkpoint_every: int = knob(200, 1, 10000000)
    # NerfTree
    tree_subdiv: int = knob(3, 1, 16)          # fine voxels per coarse voxel along each axis
    tree_visibility: float = knob(0.001, 0.0, 1.0)  # drop coarse voxels that no rig view weighs above this
    # report
    report_batch: int = knob(8, 1, 1024)
    figure_count: int = knob(6, 0, 1000)

    # What changes how a fit executes, not the fitted network (`drwlc.training.checkpoint`):
    # the bake and the report do not enter the fit either.
    # Not `steps`: the learning-rate schedule follows it.
    EXECUTION: ClassVar[tuple] = ("device", "log_every", "checkpoint_every", "tree_subdiv",
                                  "tree_visibility", "report_batch", "figure_count")

    def validate(self, where) -> None:
        if self.aabb != "auto":
            ok = isinstance(self.aabb, list) and len(self.aabb) == 2 and all(
                isinstance(r, list) and len(r) == 3 and all(isinstance(v, (int, float)) for v in r) for r in self.aabb)
            if not ok or not all(self.aabb[0][i] < self.aabb[1][i] for i in range(3)):
                raise where.error(f".aabb={self.aabb!r} must be 'auto' or [[xmin, ymin, zmin], [xmax, ymax, zmax]] "
                                  "with min < max")
        if not self.grid_levels:
            raise where.error(".grid_levels must be a non-empty list of integers in [2, 2048]")
