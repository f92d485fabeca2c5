"""The backgrounds stage: unlabeled environment images without the object for Checking.

Random pybullet rooms of the training part of the assets split seen from random cameras
(`make_backgrounds`), or a user's own photos (`import_backgrounds`, ``backgrounds.source: folder``).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
from tqdm import tqdm

from drwlc.core.config import knob
from drwlc.core.io import atomic_dir, list_images, write_png
from drwlc.core.seeds import STREAM_BACKGROUNDS, rng_for
from drwlc.formats.transforms_json import rig_geometry
from drwlc.geometry.viewpoint import camera_position, look_at_c2w
from drwlc.sim.effects import CameraEffects
from drwlc.sim.rooms import SceneBuilder, SceneSetConfig, hide_object
from drwlc.sim.simulator import Simulator


@dataclass(frozen=True)
class BackgroundsConfig:
    """Object-free photographs of rooms, Checking's composites' backgrounds: simulated rooms of the
    training assets, or your own photos (never the evaluation-only packaged photographs)."""

    source: str = knob("simulate", choices=("simulate", "folder"),
                       help="simulate: random pybullet rooms without the object; folder: your photos (any size)")
    folder: str = knob("data/backgrounds_in", help="folder: the photos")
    count: int = knob(240, 1, 100000, help="simulate: images")
    size: int = knob(160, 16, 2048, help="simulate: image side, px")
    seed: int = knob(1, 0, 2**31 - 1, help="seed of the rooms' random streams")
    effects: CameraEffects = knob(CameraEffects(exposure_jitter=0.1, white_balance_jitter=0.05, noise_std=0.012,
                                                blur_sigma=0.5), help="simulate: camera imperfections on each room")


def make_backgrounds(cfg: SceneSetConfig, count: int, out_dir: Path, object_urdf: str,
                     effects: CameraEffects) -> None:
    """Environment photographs without the object: random rooms and cameras."""
    rng = rng_for(cfg.seed, STREAM_BACKGROUNDS)
    k = cfg.scale
    with atomic_dir(out_dir) as tmp, Simulator(object_urdf) as sim:
        hide_object(sim)
        builder = SceneBuilder(sim, exclude=object_urdf, scale=k)  # photos without the object: no look-alike either
        lighting = None
        for i in tqdm(range(count), desc="backgrounds", unit="image"):
            if i % 4 == 0:
                lighting = builder.build_room(rng)
            target = np.array([*rng.uniform(-1.0, 1.0, 2), rng.uniform(0.0, 0.6)]) * k
            eye = target + camera_position(rng.uniform(0, 360), rng.uniform(5, 80), rng.uniform(0.8, 2.5) * k)
            eye[2] = max(eye[2], 0.05 * k)
            out = sim.render_world(look_at_c2w(eye, target), cfg.size, cfg.fov_deg, lighting)
            write_png(tmp / f"{i:05d}.png", effects.apply(out["rgb"], rng))


def run_backgrounds(cfg: BackgroundsConfig, capture, rig, out) -> None:
    """The backgrounds stage: generate pybullet rooms sized to the rig (its transforms.json `rig`,
    `drwlc.formats.transforms_json.rig_geometry`), or import a folder of photos."""
    if cfg.source == "simulate":
        geometry = SceneSetConfig(size=cfg.size, fov_deg=capture.fov_deg, radius=rig_geometry(rig)[0], seed=cfg.seed)
        make_backgrounds(geometry, cfg.count, Path(out), capture.object, cfg.effects)
    else:
        import_backgrounds(Path(cfg.folder), Path(out))


def import_backgrounds(folder: Path, out_dir: Path) -> None:
    """Copy a user's photos (any size) as PNG; unreadable files stop the stage, naming them."""
    from drwlc.core.io import read_rgb

    files = list_images(folder, "background folder")
    with atomic_dir(out_dir) as tmp:
        for i, path in enumerate(tqdm(files, desc="import backgrounds", unit="image")):
            write_png(tmp / f"{i:05d}.png", read_rgb(path))
