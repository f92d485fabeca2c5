"""Render-and-compare refinement of detections' 6-DoF poses through the NerfTree (see `refiner`)."""

from drwlc.refine.config import RefineConfig
from drwlc.refine.refiner import Refined, Refiner

__all__ = ["RefineConfig", "Refined", "Refiner"]
