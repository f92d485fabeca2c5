"""The ``clean`` test set: random viewpoints of the object alone on the white backdrop."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from tqdm import tqdm

from drwlc.core.io import atomic_dir, write_png
from drwlc.core.seeds import STREAM_TEST_CLEAN, rng_for
from drwlc.formats.coco import CocoBuilder
from drwlc.geometry.boxes import mask_to_box
from drwlc.geometry.pose6d import c2w_to_Rt
from drwlc.geometry.viewpoint import viewpoint_to_c2w
from drwlc.sim.rooms import SceneSetConfig
from drwlc.sim.simulator import Simulator
from drwlc.testsets.framing import pose_fields, random_viewpoint, set_intrinsics


def make_clean_test(cfg: SceneSetConfig, count: int, out_dir: Path, object_urdf: str) -> None:
    """Random viewpoints of the object alone on the white backdrop, exact boxes and masks."""
    rng = rng_for(cfg.seed, STREAM_TEST_CLEAN)
    coco = CocoBuilder(info={"description": "drwlc clean test set: exact ground truth"})
    k = set_intrinsics(cfg).opencv_matrix().tolist()
    with atomic_dir(out_dir) as tmp, Simulator(object_urdf) as sim:
        for i in tqdm(range(count), desc="test clean", unit="image"):
            theta, phi, gamma = random_viewpoint(rng, cfg)
            c2w = viewpoint_to_c2w(theta, phi, gamma)
            out = sim.render(c2w, cfg.size, cfg.fov_deg)
            box = mask_to_box(out["mask"])
            name, mask_name = f"images/{i:05d}.png", f"masks/{i:05d}.png"
            write_png(tmp / name, out["rgb"])
            write_png(tmp / mask_name, out["mask"].astype(np.uint8) * 255)
            image_id = coco.add_image(name, cfg.size, cfg.size, mask_file=mask_name, K=k)
            coco.add_annotation(image_id, box, theta, phi, gamma, visible_fraction=1.0, **pose_fields(*c2w_to_Rt(c2w)))
        coco.write(tmp / "annotations.json")
