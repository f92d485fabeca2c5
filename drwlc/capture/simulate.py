"""The simulated rig: the 52 views of the true object, and exact renders at held-out poses.

`simulate_capture` renders the rig's 52 views of the true object against the white backdrop
and makes them look like a real capture (per-camera exposure and white balance, sensor noise,
slight blur, light from a fixed direction). It writes

* ``<rig>/images/NNN.png`` and ``<rig>/transforms.json``: what training may read;
* ``<gt>/masks/NNN.png`` and ``<gt>/boxes.json`` (COCO): exact ground truth for tests
  and evaluation only; a separate folder so no training stage can depend on it.

The rig radius is resolved once, here (``capture.radius``: a number, or ``auto`` to size the
rig to the object's bounding sphere, `CaptureConfig.rig_radius`), and recorded in
``<rig>/transforms.json`` as ``rig_radius``: watch, check, learn's pose code, the test sets and
the backgrounds read it there (`drwlc.formats.transforms_json.rig_geometry`) instead of
re-deriving it. The light the simulated rig was captured under is recorded there too
(``lighting``), so a render of the fitted NeRF can be relit (`drwlc.nerf.relight`).
"""

from __future__ import annotations

import math
from dataclasses import asdict
from pathlib import Path

import numpy as np
from tqdm import tqdm

from drwlc.capture.config import CaptureConfig
from drwlc.core.io import atomic_dir, write_png
from drwlc.core.seeds import STREAM_CAPTURE, STREAM_HELDOUT, rng_for
from drwlc.formats.coco import CocoBuilder
from drwlc.formats.transforms_json import Frame, Transforms, write_transforms
from drwlc.geometry.boxes import mask_to_box
from drwlc.geometry.viewpoint import rig_viewpoints, viewpoint_to_c2w


def simulate_capture(cfg: CaptureConfig, rig_dir: Path, gt_dir: Path) -> Transforms:
    """Render the rig's 52 views with camera effects; write images, poses and ground truth.

    The rig radius is resolved here, once (`CaptureConfig.rig_radius`), and recorded in
    transforms.json (``rig_radius``, with the object's ``object_radius``) for every later stage."""
    from drwlc.sim.simulator import Simulator

    rng = rng_for(cfg.seed, STREAM_CAPTURE)
    frames, gt = [], CocoBuilder(info={"description": "exact ground truth of the rig capture"})
    with atomic_dir(rig_dir) as rig_tmp, atomic_dir(gt_dir) as gt_tmp, Simulator(cfg.object, cfg.lighting()) as sim:
        radius = cfg.rig_radius(sim.bounding_radius)
        for i, (theta, phi, gamma) in enumerate(tqdm(rig_viewpoints(radius, cfg.top_elevation), desc="capture",
                                                     unit="view")):
            c2w = viewpoint_to_c2w(theta, phi, gamma)
            out = sim.render(c2w, cfg.size, cfg.fov_deg)
            name = f"images/{i:03d}.png"
            write_png(rig_tmp / name, cfg.effects.apply(out["rgb"], rng))
            write_png(gt_tmp / f"masks/{i:03d}.png", out["mask"].astype(np.uint8) * 255)
            frames.append(Frame(file_path=name, c2w=c2w))
            image_id = gt.add_image(name, cfg.size, cfg.size, mask_file=f"masks/{i:03d}.png")
            box = mask_to_box(out["mask"])
            if box is not None:
                gt.add_annotation(image_id, box, theta, phi, gamma)
        transforms = Transforms(camera_angle_x=math.radians(cfg.fov_deg), frames=frames)
        write_transforms(rig_tmp / "transforms.json", transforms,
                         extra={"rig_radius": radius, "object_radius": sim.bounding_radius, "source": "simulate",
                                # the light baked into the images, for relighting (`drwlc.nerf.relight.rig_light`)
                                "lighting": asdict(cfg.lighting())})
        gt.write(gt_tmp / "boxes.json")
    return transforms


def heldout_viewpoints(cfg: CaptureConfig, radius: float) -> np.ndarray:
    """Random poses off the rig's loops at the rig `radius` (for NeRF quality), from their own random stream."""
    rng = rng_for(cfg.seed, STREAM_HELDOUT)
    theta = rng.uniform(0.0, 360.0, cfg.heldout_views)
    # Elevations between and around the loops, never exactly on a rig loop.
    phi = rng.uniform(5.0, 85.0, cfg.heldout_views)
    on_loop = np.isin(np.round(phi, 3), (0.0, 30.0, 60.0, 90.0))
    phi[on_loop] += 1.0
    return np.stack([theta, phi, np.full_like(theta, radius)], 1)


def render_heldout(cfg: CaptureConfig, out_dir: Path, radius: float) -> None:
    """Exact renders (no camera effects) and masks at held-out poses, as transforms.json."""
    from drwlc.sim.simulator import Simulator

    frames = []
    with atomic_dir(out_dir) as tmp, Simulator(cfg.object, cfg.lighting()) as sim:
        for i, (theta, phi, gamma) in enumerate(tqdm(heldout_viewpoints(cfg, radius), desc="heldout", unit="view")):
            c2w = viewpoint_to_c2w(theta, phi, gamma)
            out = sim.render(c2w, cfg.size, cfg.fov_deg)
            write_png(tmp / f"images/{i:03d}.png", out["rgb"])
            write_png(tmp / f"masks/{i:03d}.png", out["mask"].astype(np.uint8) * 255)
            frames.append(Frame(file_path=f"images/{i:03d}.png", c2w=c2w))
        write_transforms(tmp / "transforms.json", Transforms(math.radians(cfg.fov_deg), frames),
                         extra={"ground_truth": True, "masks": "masks"})
