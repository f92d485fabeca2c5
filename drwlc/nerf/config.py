"""The `nerf_fit` section of params.yaml: every knob of the fit, with its range.

The defaults are params.yaml's (tests/test_config.py holds them to it).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

from drwlc.core.config import knob


@dataclass(frozen=True)
class NerfFitConfig:
    """E-NeRF fitted to the rig capture (valid and pivotal sampling), baked into a NerfTree. Lengths
    are in units of the reference 1.3 rig radius (scaled by rig radius / 1.3)."""

    seed: int = knob(0, 0, 2**31 - 1, help="seed of the fit's initialisation and ray batches")
    device: str = knob("cpu", choices=("auto", "cpu", "cuda"), help="auto | cpu | cuda (this build fits on the CPU)")
    # capture checks
    min_frames: int = knob(8, 1, 100000, help="fewer rig frames is an error", fixed=True)
    centre_tolerance: float = knob(0.1, 0.0, 10.0, fixed=True,
                                   help="optical axes may miss the common centre by this share of the camera distance")
    # scene box and silhouette prior
    aabb: object = knob("auto", help="auto (the silhouettes' visual hull) or [[xmin, ymin, zmin], [xmax, ymax, zmax]]")
    aabb_margin: float = knob(0.02, 0.0, 100.0, help="added around the hull's box", fixed=True)
    hull: bool = knob(True, help="occupancy restricted to the visual hull")
    hull_threshold: float = knob(0.08, 0.0, 1.0, fixed=True,
                                                 help="colour distance from the backdrop that counts as foreground")
    hull_dilate_px: int = knob(2, 0, 64, help="silhouettes grown by this, px", fixed=True)
    hull_min_background_views: int = knob(3, 1, 100000, fixed=True,
                                          help="a voxel is empty once this many views see backdrop through it")
    # field (network)
    grid_levels: list[int] = knob([16, 32, 64, 128], items=(2, 2048),
                                  help="the field's dense feature grids, cells on the longest axis")
    grid_features: int = knob(4, 1, 64, help="features a grid level")
    hidden: int = knob(64, 4, 1024, help="MLP width")
    # sampling
    coarse_res: int = knob(64, 4, 1024, help="occupancy grid (the NerfTree's coarse voxels), cells on the longest axis")
    coarse_step: float = knob(1.0, 0.05, 10.0, help="coarse sample step, coarse voxels", fixed=True)
    pivot_threshold: float = knob(0.001, 0.0, 1.0, help="coarse weight that makes an interval a pivot", fixed=True)
    fine_per_pivot: int = knob(4, 1, 64, help="fine samples a pivot interval", fixed=True)
    pivot_dilate: int = knob(1, 0, 8, help="neighbouring intervals refined on each side of a pivot", fixed=True)
    max_pivots: int = knob(3, 0, 1024, help="heaviest pivots kept a ray (0: all)", fixed=True)
    near: float = knob(0.05, 0.0, 1e6, help="nothing rendered nearer than this to a camera", fixed=True)
    # occupancy grid updates
    occupancy_momentum: float = knob(0.95, 0.0, 1.0, fixed=True,
                                                     help="occupancy density <- max(momentum x old, network)")
    occupancy_threshold: float = knob(0.01, 1e-6, 0.99, fixed=True,
                                                        help="opacity of one coarse step that marks a voxel occupied")
    occupancy_interval: int = knob(16, 1, 1000000, help="training steps between occupancy updates")
    bounds_every: int = knob(4, 1, 1000000, fixed=True,
                                            help="occupancy updates between refreshes of the rays' depth bounds")
    # training
    # 500 steps kept the held-out PSNR but their check models lost on the held-out sets (docs/experiments.md)
    steps: int = knob(1000, 0, 10000000, help="optimizer steps")
    batch_rays: int = knob(4096, 16, 10000000, help="rays a step")
    lr_grid: float = knob(0.03, 0.0, 10.0, help="the feature grids' learning rate")
    lr_mlp: float = knob(0.01, 0.0, 10.0, help="the MLP's learning rate")
    lr_min_ratio: float = knob(0.1, 0.0, 1.0, fixed=True,
                                              help="final learning rate as a share of the first (exponential decay)")
    appearance: bool = knob(True, help="per-camera colour gains (exposure, white balance)")
    log_every: int = knob(25, 1, 1000000, help="steps between curve points and progress updates")
    checkpoint_every: int = knob(200, 1, 10000000,
                                 help="steps between resumable checkpoints (.cache/nerf_fit, removed on success)")
    # NerfTree
    tree_subdiv: int = knob(3, 1, 16, help="NerfTree fine voxels a coarse voxel along each axis", fixed=True)
    tree_visibility: float = knob(0.001, 0.0, 1.0, fixed=True,
                                                   help="coarse voxels no rig view weighs above this are not baked")
    # report
    report_batch: int = knob(8, 1, 1024, help="views a render call in the held-out report")
    figure_count: int = knob(6, 0, 1000, help="views in reports/nerf_fit/heldout.png (0: neither it nor relit.png)")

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
