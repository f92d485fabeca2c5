"""Cluttered pybullet rooms: floors, walls, furniture, distractors and occluders, and their light.

A room is a textured or coloured floor and walls, furniture and distractor objects from
pybullet_data, and lighting drawn at random, dressed from one part of the assets split
(`drwlc.sim.assets`). Rooms are laid out around the demo racecar at the reference rig radius
(`REFERENCE_RADIUS`); for a rig of another radius (``capture.radius: auto`` sizes it to the
object) everything in a room (its size, furniture, distractors and where they stand, occluders,
the backgrounds' cameras) is scaled by rig radius / REFERENCE_RADIUS (`SceneSetConfig.scale`),
so the object, the clutter and the camera keep the racecar's proportions whatever the object's
size. The object stands on the floor (`drwlc.sim.simulator.Simulator.resting_height`).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pybullet
import pybullet_data

from drwlc.core.io import write_png
from drwlc.geometry.viewpoint import REFERENCE_RADIUS
from drwlc.sim.assets import TRAIN_ASSETS, Assets, package_photo, same_object
from drwlc.sim.lighting import eval_lighting
from drwlc.sim.simulator import Lighting, Simulator


def _random_rgba(rng: np.random.Generator) -> list[float]:
    return [*rng.uniform(0.1, 0.95, 3).tolist(), 1.0]


def _box_body(client: int, half_extents, position, rgba, texture=None) -> int:
    shape = pybullet.createVisualShape(pybullet.GEOM_BOX, halfExtents=list(half_extents),
                                       rgbaColor=rgba, physicsClientId=client)
    body = pybullet.createMultiBody(baseMass=0, baseVisualShapeIndex=shape,
                                    basePosition=list(position), physicsClientId=client)
    if texture is not None:
        pybullet.changeVisualShape(body, -1, textureUniqueId=texture, rgbaColor=[1, 1, 1, 1],
                                   physicsClientId=client)
    return body


class SceneBuilder:
    """Builds and tears down random rooms inside a Simulator's world; `exclude` (the object's
    URDF) never appears among the distractors (`same_object`); `scale` sizes the rooms (see
    the module docstring); `assets` is the part of the split the rooms are dressed from."""

    def __init__(self, sim: Simulator, exclude: str | None = None, scale: float = 1.0,
                 assets: Assets = TRAIN_ASSETS):
        import tempfile

        self.sim = sim
        self.scale = float(scale)
        self.assets = assets
        self.bodies: list[int] = []
        root = Path(pybullet_data.getDataPath())
        self.textures = [pybullet.loadTexture(str(root / t), physicsClientId=sim.client)
                         for t in assets.textures if (root / t).is_file()]
        if assets.package_textures:
            # pybullet loads textures from files: the package's photos go through a scratch folder.
            with tempfile.TemporaryDirectory(prefix="drwlc-textures-") as tmp:
                for name in assets.package_textures:
                    path = Path(tmp) / Path(name).with_suffix(".png").name
                    write_png(path, package_photo(name))
                    self.textures.append(pybullet.loadTexture(str(path), physicsClientId=sim.client))
        self.patterns = [pybullet.loadTexture(str(root / t), physicsClientId=sim.client)
                         for t in assets.floor_patterns if (root / t).is_file()]
        self.distractors = [(u, s) for u, s in assets.distractors
                            if (root / u).is_file() and not (exclude and same_object(exclude, u))]
        self.furniture = [(u, s) for u, s in assets.furniture if (root / u).is_file()]

    def clear(self) -> None:
        for b in self.bodies:
            self.sim.remove(b)
        self.bodies = []

    def _texture_or_none(self, rng) -> int | None:
        return self.textures[rng.integers(len(self.textures))] if rng.random() < 0.5 else None

    def build_room(self, rng: np.random.Generator, keep_clear: np.ndarray | None = None,
                   keep_radius: float = 0.45, patterned_floor: bool = False) -> Lighting:
        """A floor, four walls, furniture and distractors; nothing within `keep_radius`
        (horizontally) of `keep_clear` except what `place_occluder` adds later. A
        `patterned_floor` is always a checkerboard or tile texture."""
        self.clear()
        c, k = self.sim.client, self.scale
        keep_radius *= k
        half = rng.uniform(2.5, 4.0) * k
        floor = self.patterns[rng.integers(len(self.patterns))] if patterned_floor else self._texture_or_none(rng)
        self.bodies.append(_box_body(c, [half, half, 0.01 * k], [0, 0, -0.01 * k], _random_rgba(rng), floor))
        for side in range(4):
            angle = side * np.pi / 2
            pos = [half * np.cos(angle), half * np.sin(angle), 1.5 * k]
            ext = [0.02 * k, half, 1.5 * k] if side % 2 == 0 else [half, 0.02 * k, 1.5 * k]
            self.bodies.append(_box_body(c, ext, pos, _random_rgba(rng), self._texture_or_none(rng)))
        self.bodies.append(_box_body(c, [half, half, 0.01 * k], [0, 0, 3.0 * k], _random_rgba(rng)))
        for _ in range(rng.integers(1, 3)):
            urdf, scale = self.furniture[rng.integers(len(self.furniture))]
            self._place(urdf, scale * rng.uniform(0.8, 1.2) * k, rng, 0.9 * k, 2.2 * k, keep_clear,
                        keep_radius + 0.5 * k)
        for _ in range(rng.integers(4, 10)):
            urdf, scale = self.distractors[rng.integers(len(self.distractors))]
            self._place(urdf, scale * rng.uniform(0.7, 1.3) * k, rng, 0.3 * k, 1.8 * k, keep_clear, keep_radius)
        return self.random_lighting(rng) if self.assets is TRAIN_ASSETS else eval_lighting(rng)

    def _place(self, urdf, scale, rng, r_min, r_max, keep_clear, keep_radius) -> None:
        centre = np.zeros(2) if keep_clear is None else keep_clear[:2]
        for _ in range(20):
            r, a = rng.uniform(r_min, r_max), rng.uniform(0, 2 * np.pi)
            xy = centre + r * np.array([np.cos(a), np.sin(a)])
            if keep_clear is None or np.linalg.norm(xy - keep_clear[:2]) > keep_radius:
                break
        q = pybullet.getQuaternionFromEuler([0, 0, rng.uniform(0, 2 * np.pi)])
        rgba = _random_rgba(rng) if rng.random() < 0.5 else None
        self.bodies.append(self.sim.load(urdf, [xy[0], xy[1], 0.0], q, scale, rgba=rgba))

    def place_occluder(self, rng: np.random.Generator, eye: np.ndarray, target: np.ndarray) -> None:
        """A distractor on the line of sight, between the camera and the object."""
        k = self.scale
        t = rng.uniform(0.3, 0.6)
        pos = target + t * (eye - target)
        pos[:2] += rng.normal(0, 0.05, 2) * k
        urdf, scale = self.distractors[rng.integers(len(self.distractors))]
        q = pybullet.getQuaternionFromEuler([0, 0, rng.uniform(0, 2 * np.pi)])
        self.bodies.append(self.sim.load(urdf, [pos[0], pos[1], max(pos[2] - 0.1 * k, 0.0)], q,
                                         scale * rng.uniform(0.6, 1.0) * k))

    @staticmethod
    def harsh_lighting(rng: np.random.Generator) -> Lighting:
        """A strong light from any direction, down to grazing (2 degrees above the floor), over
        little ambient light, shadows on: what the NeRF's rig light never showed."""
        a = rng.uniform(0, 2 * np.pi)
        elevation = rng.uniform(np.radians(2.0), np.radians(80.0))
        direction = (np.cos(a) * np.cos(elevation), np.sin(a) * np.cos(elevation), np.sin(elevation))
        tint = 1.0 - rng.uniform(0, 0.3, 3)
        return Lighting(direction=tuple(direction), color=tuple(tint), ambient=rng.uniform(0.15, 0.45),
                        diffuse=rng.uniform(0.5, 0.9), specular=rng.uniform(0.0, 0.4), shadow=True)

    @staticmethod
    def random_lighting(rng: np.random.Generator) -> Lighting:
        a = rng.uniform(0, 2 * np.pi)
        elevation = rng.uniform(0.3, 1.4)
        direction = (np.cos(a) * np.cos(elevation), np.sin(a) * np.cos(elevation), np.sin(elevation))
        tint = 1.0 - rng.uniform(0, 0.15, 3)
        return Lighting(direction=tuple(direction), color=tuple(tint), ambient=rng.uniform(0.4, 0.8),
                        diffuse=rng.uniform(0.2, 0.6), specular=rng.uniform(0.0, 0.2),
                        shadow=bool(rng.random() < 0.7))


@dataclass(frozen=True)
class SceneSetConfig:
    """The geometry a set of scenes is drawn with: its image size, and the capture's camera."""

    size: int = 128
    fov_deg: float = 40.0
    radius: float = REFERENCE_RADIUS   # the rig radius (transforms.json's rig_radius)
    gamma_range: tuple = (0.85, 1.15)  # relative to the rig radius
    seed: int = 1000

    @property
    def scale(self) -> float:
        """How much larger than the reference rooms this rig's rooms are (module docstring)."""
        return self.radius / REFERENCE_RADIUS


def hide_object(sim: Simulator) -> None:
    """Move the object far outside every room."""
    pybullet.resetBasePositionAndOrientation(sim.object_id, [0, 0, -50], [0, 0, 0, 1],
                                             physicsClientId=sim.client)
