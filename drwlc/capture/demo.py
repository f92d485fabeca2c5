"""A capture folder made the way a person's looks, from the simulator: for the folder-capture
tests and benchmark, and for trying `capture.source: folder` without a camera.

Not the rig's layout: cameras on a rough hemisphere at varying distances, aimed near (not at)
the object's centre, with a little roll; a non-square OPENCV camera; RGBA frames (the object's
mask in the alpha channel) on a textured backdrop; nerfstudio's transforms.json.
"""

from __future__ import annotations

import json
from pathlib import Path

import cv2
import numpy as np

from drwlc.geometry.viewpoint import look_at_c2w


def _rolled(c2w: np.ndarray, deg: float) -> np.ndarray:
    c, s = np.cos(np.radians(deg)), np.sin(np.radians(deg))
    out = c2w.copy()
    out[:3, :2] = c2w[:3, :2] @ np.array([[c, s], [-s, c]])
    return out


def make_demo_capture(folder, object_urdf: str = "racecar/racecar.urdf", count: int = 60, width: int = 160,
                      height: int = 120, fov_deg: float = 55.0, distance=(1.2, 1.6), elevation=(8.0, 75.0),
                      roll_std: float = 2.0, seed: int = 0) -> None:
    """Write `count` RGBA frames and transforms.json into `folder` (module docstring)."""
    from drwlc.sim.simulator import Simulator

    folder = Path(folder)
    rng = np.random.default_rng(seed)
    (folder / "images").mkdir(parents=True, exist_ok=True)
    side = max(width, height)
    f = 0.5 * side / np.tan(np.radians(fov_deg) / 2)
    rows, cols = slice((side - height) // 2, (side - height) // 2 + height), slice((side - width) // 2,
                                                                                   (side - width) // 2 + width)
    frames = []
    with Simulator(object_urdf) as sim:
        for i in range(count):
            theta, phi = np.radians(rng.uniform(0, 360)), np.radians(rng.uniform(*elevation))
            eye = rng.uniform(*distance) * np.array([np.cos(phi) * np.cos(theta), np.cos(phi) * np.sin(theta),
                                                     np.sin(phi)])
            c2w = _rolled(look_at_c2w(eye, rng.normal(0, 0.01, 3)), rng.normal(0, roll_std))
            square = sim.render(c2w, side, float(np.degrees(2 * np.arctan(side / (2 * f)))))
            rgb, mask = square["rgb"][rows, cols], square["mask"][rows, cols]
            yy, xx = np.mgrid[:height, :width]
            backdrop = (((yy // 6 + xx // 6) % 2)[..., None] * rng.uniform(40, 120, 3) + 60
                        + rng.normal(0, 6, (height, width, 3)))
            photo = np.where(mask[..., None], rgb, np.clip(backdrop, 0, 255).astype(np.uint8))
            name = f"images/frame_{i:04d}.png"
            cv2.imwrite(str(folder / name), np.dstack([photo[..., ::-1], mask.astype(np.uint8) * 255]))
            frames.append({"file_path": name, "transform_matrix": c2w.tolist()})
    doc = {"camera_model": "OPENCV", "fl_x": f, "fl_y": f, "cx": width / 2, "cy": height / 2, "w": width,
           "h": height, "k1": 0.0, "k2": 0.0, "p1": 0.0, "p2": 0.0, "frames": frames}
    (folder / "transforms.json").write_text(json.dumps(doc, indent=1))
