"""The `capture` section of params.yaml: the simulated rig, a user's folder or photos, and the rig's radius;
with photos, structure from motion (`SfmConfig`) and the masks cut from the capture's geometry (`SegmentConfig`)."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from drwlc.core.config import knob
from drwlc.geometry.symmetry import check_symmetry
from drwlc.sim.effects import CameraEffects

# The demo object (DESIGN.md): pybullet_data's racecar, loaded at the origin.
DEFAULT_OBJECT = "racecar/racecar.urdf"
AUTO = "auto"  # capture.radius: sized to the object (`rig_radius`)
CAMERA_MODELS = ("SIMPLE_PINHOLE", "PINHOLE", "SIMPLE_RADIAL", "RADIAL", "OPENCV")  # COLMAP's, without fisheye


@dataclass(frozen=True)
class SfmConfig:
    """`capture.sfm`: structure from motion of a folder of photos (pycolmap, `drwlc.capture.sfm`)."""

    camera_model: str = knob("SIMPLE_RADIAL", choices=CAMERA_MODELS,
                             help="one camera for all photos: SIMPLE_PINHOLE, PINHOLE, SIMPLE_RADIAL (f, cx, cy, k1), "
                                  "RADIAL or OPENCV")
    max_image_size: int = knob(1600, 100, 20000, help="features found at this longest side, px", fixed=True)
    max_features: int = knob(8192, 100, 100000, help="SIFT features a photo", fixed=True)
    min_registered: int = knob(20, 3, 100000, help="fewer photos registered is an error")
    seed: int = knob(0, 0, 2**31 - 1, help="seed of COLMAP's random choices", fixed=True)


@dataclass(frozen=True)
class SegmentConfig:
    """`capture.segment`: the object's masks from the capture's own geometry (`drwlc.capture.masks`).
    Lengths are shares of the median camera distance, so they hold at any scale."""

    table_tolerance: float = knob(0.005, 1e-4, 0.2, help="sparse points this near the table plane are the table")
    min_height: float = knob(0.008, 0.0, 0.5, help="the object's points stand at least this above the table")
    object_radius: float = knob(0.5, 0.05, 2.0, help="and lie within this of the cameras' look-at axis")
    hull_margin: float = knob(0.02, 0.0, 0.5, help="their convex hull grown by this")
    region_px: int = knob(6, 0, 200, help="its projection in a photo grown by this, px at work_size")
    grabcut_iterations: int = knob(5, 1, 50, help="GrabCut iterations a photo")
    work_size: int = knob(640, 64, 8192, help="masks cut at this longest side, px, then resized")


@dataclass(frozen=True)
class CaptureConfig:
    """The object's views on the rig: the demo object simulated, a real capture imported from a
    folder, or photos alone (poses by structure from motion, masks from the geometry)."""

    source: str = knob("simulate", choices=("simulate", "folder", "photos"),
                       help="simulate: the demo object in pybullet's CPU renderer; folder: a real capture in folder "
                            "(transforms.json); photos: images alone in folder (docs/your-object.md)")
    folder: str = knob("data/capture_in", help="the capture's folder (source folder or photos)")
    object: str = knob(DEFAULT_OBJECT, help="simulate: a URDF inside pybullet_data, or a path")
    size: int = knob(128, 16, 2048, help="rig image width = height, px")
    fov_deg: float = knob(40.0, 5.0, 120.0, help="rig camera's horizontal field of view, degrees")
    radius: Any = knob(1.3, help="rig radius (camera distance, scene units) in [0.1, 100], or auto: sized to the "
                                 "object by fill (`rig_radius`)")
    fill: float = knob(0.6, 0.05, 1.0,
                       help="radius auto: the object's bounding sphere as a share of the image half-width")
    symmetry: Any = knob(None, help="null, n (n-fold about the object's up axis) or continuous: theta also scored "
                                    "modulo it")
    top_elevation: float = knob(90.0, 60.0, 90.0, help="elevation of the 4-camera top ring, degrees", fixed=True)
    light_direction: list = knob([0.6, 0.4, 1.0], length=3, items=(-1e6, 1e6),
                                 help="world direction toward the simulated rig's light", fixed=True)
    heldout_views: int = knob(24, 1, 10000, help="simulate: exact renders off the rig for the NeRF's held-out quality")
    heldout_share: float = knob(0.15, 0.0, 0.5, help="folder: share of the frames kept out of training (spread over "
                                                     "the viewing sphere), the capture_heldout test sets")
    seed: int = knob(0, 0, 2**31 - 1, help="seed of the simulated rig's random streams")
    effects: CameraEffects = knob(CameraEffects(), help="simulate: a real capture's per-camera imperfections")
    orient: str = knob("auto", choices=("auto", "given"),
                       help="folder / photos: auto: up, azimuth, centre and scale from the cameras; given: the "
                            "capture's own axes and units, only the centre moved (folder only)")
    scale: Any = knob(None,
                      help="null: median camera distance -> the rig radius; > 0: metres a unit of the capture's poses")
    masks: str = knob("auto", choices=("auto", "white", "geometry"),
                      help="auto: masks/ or alpha, else geometry (photos) or white (folder); white: the backdrop is "
                           "white; geometry: cut from structure from motion's points (photos)")
    sfm: SfmConfig = knob(SfmConfig(), help="photos: structure from motion (pycolmap)")
    segment: SegmentConfig = knob(SegmentConfig(), help="photos: masks from the geometry", fixed=True)

    def validate(self, where) -> None:
        if not np.linalg.norm(self.light_direction) > 0:
            raise where.error(".light_direction must be a non-zero 3-vector")
        r = self.radius
        if r != AUTO and (isinstance(r, bool) or not isinstance(r, (int, float)) or not 0.1 <= r <= 100.0):
            raise where.error(f".radius={r!r} must be a number in [0.1, 100] (scene units) or {AUTO}")
        check_symmetry(self.symmetry, f"{where}.symmetry")
        k = self.scale
        if k is not None and (isinstance(k, bool) or not isinstance(k, (int, float)) or not math.isfinite(k)
                              or not k > 0):
            raise where.error(f".scale={k!r} must be a positive number (metres a unit of the capture's poses, e.g. "
                              "your object's longest side in metres / its length in the capture) or null")
        if self.orient == "given" and k is not None:
            raise where.error(f".scale={k!r} scales an oriented capture; capture.orient: given keeps the capture's "
                              "own units: set capture.scale: null or capture.orient: auto")
        if self.source == "photos" and self.orient == "given":
            raise where.error(".orient=given needs poses in the object's axes; capture.source: photos has none "
                              "(structure from motion's world is arbitrary): set capture.orient: auto")
        if self.source != "photos" and self.masks == "geometry":
            raise where.error(f".masks=geometry cuts masks from structure from motion's points: set "
                              f"capture.source: photos (capture.source is {self.source})")

    @property
    def norm_radius(self) -> float:
        """The rig radius a folder capture's cameras are scaled to (`scale: null`)."""
        return float(self.radius) if self.radius != AUTO else 1.3

    def lighting(self):
        from drwlc.sim.simulator import Lighting

        return Lighting(direction=tuple(float(v) for v in self.light_direction))

    def rig_radius(self, bounding_radius: float) -> float:
        """The rig radius for an object whose bounding sphere has `bounding_radius`: the number
        given, or with ``radius: auto`` the distance at which that sphere's radius is `fill` of
        the image's half-width (so any object fills a similar share of the image and never
        leaves it; the demo racecar gets 1.31 at the default fill and field of view)."""
        if self.radius != AUTO:
            return float(self.radius)
        return float(bounding_radius / (self.fill * math.tan(math.radians(self.fov_deg) / 2.0)))
