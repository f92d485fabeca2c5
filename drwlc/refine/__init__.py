"""Render-and-compare refinement of detections' 6-DoF poses through the NerfTree (see `refiner`)."""

from drwlc.core.errors import InputError
from drwlc.refine.config import RefineConfig
from drwlc.refine.refiner import Refined, Refiner

__all__ = ["RefineConfig", "Refined", "Refiner", "check_nerf"]


def check_nerf(model, nerf) -> None:
    """InputError when the NeRF in `nerf` is not the one the model's renders came from (their
    `nerf_id`s differ); models or NeRFs that carry no id are taken on trust."""
    from drwlc.nerf import read_meta

    ours, theirs = (getattr(model, "meta", None) or {}).get("nerf_id"), read_meta(nerf).get("nerf_id")
    if ours and theirs and ours != theirs:
        raise InputError(f"{nerf}: this NerfTree (id {theirs}) is not the one the model was trained from "
                         f"(id {ours}): refinement would compare the images with another object")
