"""Cluttered pybullet environments: unlabeled backgrounds and the held-out test sets.

A scene is a room (textured or coloured floor and walls), furniture and distractor
objects from pybullet_data, and lighting drawn at random. Backgrounds are scenes
without the object. The test sets are drawn from the true object with exact ground
truth and their own random streams (see `drwlc.rig.rng_for`):

* ``clean``: random viewpoints of the object alone on the white backdrop;
* ``scenes``: the object placed in a scene, off-centre, among distractors that may
  occlude it; its box is the box of its visible pixels and its viewpoint is the
  camera's (theta, phi, gamma) in the object's own frame;
* ``shadows``: harder rooms, as a real one can be: cast shadows always on, light from any
  direction down to grazing, strongly textured floors (checkerboards, tiles), the object
  anywhere in the frame and partly outside it, among distractors.

Distractors are never the object itself (`same_object`: the same URDF file name, or a URDF
that draws any of the object's visual meshes).

Rooms are laid out around the demo racecar at the reference rig radius (`REFERENCE_RADIUS`);
for a rig of another radius (``capture.radius: auto`` sizes it to the object) everything in a
room (its size, furniture, distractors and where they stand, occluders, the backgrounds'
cameras) is scaled by rig radius / REFERENCE_RADIUS, so the object, the clutter and the camera
keep the racecar's proportions whatever the object's size. The object stands on the floor
(`drwlc.sim.Simulator.resting_height`).

Each annotation also carries the exact 6-DoF pose, ``R`` (9 numbers, row by row) and ``t``
(3, scene units) of the object (rig frame) in the OpenCV camera, and each image its
intrinsics ``K`` (3 x 3, OpenCV's integer pixel centres, `Intrinsics.opencv_matrix`). With
``testsets.bop`` the stage (`drwlc.testsets`) also writes each set in BOP layout (`drwlc.bop`).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pybullet
import pybullet_data
from tqdm import tqdm

from drwlc.boxes import mask_to_box
from drwlc.coco import CocoBuilder
from drwlc.config import knob
from drwlc.effects import CameraEffects
from drwlc.io import atomic_dir, list_images, write_png
from drwlc.poses import (REFERENCE_RADIUS, Intrinsics, c2w_to_Rt, c2w_to_viewpoint, camera_position, look_at_c2w,
                         rig_geometry, viewpoint_to_c2w)
from drwlc.rig import (STREAM_BACKGROUNDS, STREAM_TEST_CLEAN, STREAM_TEST_ROOMS_HELDOUT, STREAM_TEST_SCENES,
                       STREAM_TEST_SHADOWS, rng_for)
from drwlc.sim import Lighting, Simulator

# ---------------------------------------------------------------------------------------------
# Every source of appearance, split into a training part and an evaluation part (DESIGN.md,
# "Training and evaluation data never share a source"). tests/test_assets_split.py keeps the two
# disjoint: no file, mesh, light model or camera effect of one part is in the other.
#
# TRAINING part: what Checking's backgrounds (the `backgrounds` stage) are built from. The
# in-house `scenes` and `shadows` test sets predate the split and are drawn from it too: they are
# kept for continuity, but they measure memory of this generator, not robustness.
TEXTURES = ["checker_blue.png", "checker_grid.jpg", "tex256.png", "uvmap.png", "table/table.png",
            "cube.png", "duckCM.png"]
FURNITURE = [("table/table.urdf", 1.0), ("table_square/table_square.urdf", 1.0), ("tray/traybox.urdf", 1.0)]
DISTRACTORS = [("duck_vhacd.urdf", 1.0), ("teddy_vhacd.urdf", 1.5), ("sphere2red.urdf", 0.15),
               ("cube_small.urdf", 2.0), ("lego/lego.urdf", 2.0), ("jenga/jenga.urdf", 2.0),
               ("objects/mug.urdf", 1.5), ("soccerball.urdf", 0.25), ("r2d2.urdf", 0.35),
               ("domino/domino.urdf", 3.0)] + \
              [(f"random_urdfs/{i:03d}/{i:03d}.urdf", 2.5) for i in range(0, 40, 3)]
FLOOR_PATTERNS = ["checker_blue.png", "checker_grid.jpg", "tex256.png"]  # the shadows set's floors
TRAIN_LIGHTS = ("room",)  # `SceneBuilder.random_lighting` (the shadows set's `harsh` is in-house, not training)
TRAIN_CAMERA_EFFECTS = ("exposure", "white_balance", "blur", "noise")  # `drwlc.effects.CameraEffects`

# EVALUATION part: only the held-out test sets (`rooms_heldout`, `photos`) are built from it;
# no training input may use it. Photographs shipped inside Python packages (scikit-image's
# `skimage.data`) are evaluation-only by rule: the texture photos dress the held-out rooms, the
# scene photos are the `photos` set's backgrounds (`drwlc.photos`).
EVAL_TEXTURES = ["colors16.png", "laikago/laikago_tex.jpg", "quadruped/t-motor.jpg", "heightmaps/Maze.png"]
EVAL_PACKAGE_TEXTURES = ["brick.png", "grass.png", "gravel.png"]  # skimage.data, evaluation only
EVAL_FURNITURE = [("bicycle/bike.urdf", 0.35), ("husky/husky.urdf", 0.7), ("cartpole.urdf", 0.6)]
# (mini_cheetah and laikago take a second or more to load: too slow for a room a few views;
# pr2_gripper draws r2d2's finger meshes, a training distractor)
EVAL_DISTRACTORS = [("block.urdf", 2.0), ("franka_panda/panda.urdf", 0.25),
                    ("husky/husky.urdf", 0.25), ("cartpole.urdf", 0.2)] + \
                   [(f"random_urdfs/{i:03d}/{i:03d}.urdf", 2.5) for i in range(500, 560, 4)]
EVAL_LIGHTS = ("coloured", "two_lights", "dim")    # `eval_lighting`: none of them the room light
EVAL_CAMERA_EFFECTS = ("jpeg", "vignette", "tone_curve", "chromatic_aberration")  # `drwlc.effects.EvalCameraEffects`


@dataclass(frozen=True)
class Assets:
    """One part of the split: the files a room is dressed with and what lights it."""

    name: str
    textures: tuple          # pybullet_data image files (floors, walls)
    floor_patterns: tuple    # strongly patterned floors
    furniture: tuple         # (URDF, scale)
    distractors: tuple       # (URDF, scale)
    lights: tuple
    camera_effects: tuple
    package_textures: tuple = ()  # skimage.data photos (evaluation only)


TRAIN_ASSETS = Assets("train", tuple(TEXTURES), tuple(FLOOR_PATTERNS), tuple(FURNITURE), tuple(DISTRACTORS),
                      TRAIN_LIGHTS, TRAIN_CAMERA_EFFECTS)
EVAL_ASSETS = Assets("eval", tuple(EVAL_TEXTURES), tuple(EVAL_TEXTURES), tuple(EVAL_FURNITURE),
                     tuple(EVAL_DISTRACTORS), EVAL_LIGHTS, EVAL_CAMERA_EFFECTS, tuple(EVAL_PACKAGE_TEXTURES))


def package_photo(name: str) -> np.ndarray:
    """A photograph shipped in scikit-image's `skimage.data` as (H, W, 3) uint8 RGB, read from
    the installed package's folder (nothing downloaded). Evaluation only (module docstring)."""
    import importlib.util

    import cv2

    spec = importlib.util.find_spec("skimage")
    if spec is None or not spec.submodule_search_locations:
        raise RuntimeError("scikit-image is required for the evaluation-only photographs (requirements.txt)")
    path = Path(list(spec.submodule_search_locations)[0]) / "data" / name
    image = cv2.imread(str(path), cv2.IMREAD_COLOR)
    if image is None:
        raise RuntimeError(f"{path}: not a readable image in scikit-image's data folder")
    return cv2.cvtColor(image, cv2.COLOR_BGR2RGB)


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




def urdf_file(urdf: str) -> Path:
    """A URDF's file: a path as given, else inside pybullet_data (as pybullet resolves it)."""
    path = Path(urdf)
    return path if path.is_file() else Path(pybullet_data.getDataPath()) / urdf


def visual_meshes(urdf: str) -> frozenset[Path]:
    """The mesh files a URDF draws (its visual elements), resolved; empty when unreadable."""
    import xml.etree.ElementTree as ET

    path = urdf_file(urdf)
    try:
        root = ET.parse(path).getroot()
    except (OSError, ET.ParseError):
        return frozenset()
    return frozenset((path.parent / m.get("filename", "")).resolve()
                     for m in root.iterfind(".//visual/geometry/mesh") if m.get("filename"))


def same_object(urdf: str, other: str) -> bool:
    """True when `other` would show the object `urdf`: the same file name, or a shared visual mesh
    (pybullet_data's teddy_vhacd.urdf and teddy_large.urdf are one teddy at two sizes)."""
    if Path(urdf).name == Path(other).name:
        return True
    return bool(visual_meshes(urdf) & visual_meshes(other))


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


def eval_lighting(rng: np.random.Generator) -> list[Lighting]:
    """One of the evaluation part's light models (`EVAL_LIGHTS`), as the lights to sum (pybullet's
    TinyRenderer draws one directional light a render; `render_lit` adds renders up), shadows on:
    ``coloured`` a strongly tinted light, ``two_lights`` two lights from different sides in two
    colours, ``dim`` little ambient light and a strong low light."""
    def light(elevation_range, tint, ambient, diffuse):
        a, e = rng.uniform(0, 2 * np.pi), rng.uniform(*elevation_range)
        return Lighting(direction=(np.cos(a) * np.cos(e), np.sin(a) * np.cos(e), np.sin(e)),
                        color=tuple(float(v) for v in tint), ambient=float(ambient), diffuse=float(diffuse),
                        specular=float(rng.uniform(0.0, 0.3)), shadow=True)

    model = EVAL_LIGHTS[rng.integers(len(EVAL_LIGHTS))]
    if model == "coloured":
        tint = rng.uniform(0.35, 1.0, 3)
        return [light((0.3, 1.3), tint / tint.max(), rng.uniform(0.3, 0.6), rng.uniform(0.3, 0.7))]
    if model == "two_lights":
        return [light((0.2, 1.2), 1.0 - rng.uniform(0, 0.5, 3), rng.uniform(0.15, 0.3), rng.uniform(0.25, 0.45))
                for _ in range(2)]
    return [light((0.1, 0.6), 1.0 - rng.uniform(0, 0.2, 3), rng.uniform(0.1, 0.25), rng.uniform(0.6, 0.9))]


def render_lit(sim: Simulator, c2w_world: np.ndarray, size: int, fov_deg: float, lights) -> dict:
    """`Simulator.render_world` under one Lighting or a list of them (their renders added up:
    light is additive, and each light's ambient share was drawn for a sum)."""
    if isinstance(lights, Lighting):
        return sim.render_world(c2w_world, size, fov_deg, lights)
    outs = [sim.render_world(c2w_world, size, fov_deg, light) for light in lights]
    total = np.sum([o["rgb"].astype(np.float32) for o in outs], axis=0)
    return {**outs[0], "rgb": np.clip(np.round(total), 0, 255).astype(np.uint8)}


@dataclass(frozen=True)
class BackgroundsConfig:
    """The `backgrounds` section of params.yaml (defaults: params.yaml's)."""

    source: str = knob("simulate", choices=("simulate", "folder"))  # pybullet rooms, or your photos
    folder: str = knob("data/backgrounds_in")
    count: int = knob(240, 1, 100000)
    size: int = knob(160, 16, 2048)
    seed: int = knob(1, 0, 2**31 - 1)
    effects: CameraEffects = knob(CameraEffects(exposure_jitter=0.1, white_balance_jitter=0.05, noise_std=0.012,
                                                blur_sigma=0.5))


@dataclass(frozen=True)
class TestsetsConfig:
    """The `testsets` section of params.yaml (defaults: params.yaml's)."""

    __test__ = False  # pytest: not a test class despite its name

    clean_count: int = knob(500, 1, 100000)
    scenes_count: int = knob(300, 1, 100000)
    shadows_count: int = knob(200, 0, 100000)  # the harsh-light set (0: none)
    photos_count: int = knob(200, 0, 100000)   # held-out: the object on scikit-image's photographs (0: none)
    rooms_heldout_count: int = knob(200, 0, 100000)  # held-out: rooms of the evaluation assets (0: none)
    # auto: the simulated sets for a simulated capture only; true: a folder capture of capture.object
    simulated: Any = knob("auto")
    size: int = knob(128, 16, 2048)
    gamma_range: list = knob([0.85, 1.15], length=2, items=(1e-3, 100.0))  # camera distance / capture.radius
    min_visible: float = knob(0.4, 0.0, 1.0)  # scenes: least visible share of the object when occluded
    seed: int = knob(1000, 0, 2**31 - 1)
    bop: bool = knob(True)  # also write each set in BOP layout (<set>/bop) and the model (models/)
    workers: int = knob(2, 1, 64)  # processes drawing the sets side by side (the same bytes at any count)
    effects: CameraEffects = knob(CameraEffects(exposure_jitter=0.08, white_balance_jitter=0.04, noise_std=0.012,
                                                blur_sigma=0.5))

    def validate(self, where) -> None:
        if self.gamma_range[0] > self.gamma_range[1]:
            raise where.error(f".gamma_range={self.gamma_range!r} has min > max")
        if self.simulated not in ("auto", True, False):
            raise where.error(f".simulated={self.simulated!r} must be auto, true or false")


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


def random_viewpoint(rng: np.random.Generator, cfg: SceneSetConfig) -> tuple[float, float, float]:
    """theta in [0, 360), phi in [0, 90], gamma around the rig radius."""
    lo, hi = cfg.gamma_range
    return (float(rng.uniform(0.0, 360.0)), float(rng.uniform(0.0, 90.0)),
            float(rng.uniform(lo, hi) * cfg.radius))


def set_intrinsics(cfg: SceneSetConfig) -> Intrinsics:
    """The camera of a test set's images (square, the capture's field of view)."""
    return Intrinsics.from_fov(cfg.size, cfg.fov_deg)


def pose_fields(r: np.ndarray, t: np.ndarray) -> dict:
    """An annotation's exact 6-DoF pose: R 9 numbers row by row, t 3 numbers (scene units)."""
    return {"R": [float(v) for v in np.asarray(r).reshape(-1)], "t": [float(v) for v in np.asarray(t).reshape(-1)]}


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


def yaw_matrix(yaw_deg: float) -> np.ndarray:
    c, s = np.cos(np.deg2rad(yaw_deg)), np.sin(np.deg2rad(yaw_deg))
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def camera_in_object_frame(c2w_world: np.ndarray, obj_centre, yaw_deg: float) -> np.ndarray:
    """The camera-to-object (4, 4) (OpenGL axes) of a world camera, for an object placed at
    `obj_centre` (its rig centre) and turned by `yaw_deg` about z."""
    rot = yaw_matrix(yaw_deg)
    rel = np.eye(4)
    rel[:3, :3] = rot.T @ c2w_world[:3, :3]
    rel[:3, 3] = rot.T @ (c2w_world[:3, 3] - np.asarray(obj_centre, dtype=np.float64))
    return rel


def viewpoint_in_object_frame(c2w_world: np.ndarray, obj_centre, yaw_deg: float) -> tuple[float, float, float]:
    """(theta, phi, gamma) of a world camera seen from an object placed at
    `obj_centre` (its rig centre) and turned by `yaw_deg` about z."""
    return tuple(float(v) for v in c2w_to_viewpoint(camera_in_object_frame(c2w_world, obj_centre, yaw_deg)))


def object_to_camera(c2w_world: np.ndarray, obj_centre, yaw_deg: float) -> tuple[np.ndarray, np.ndarray]:
    """The object's (R, t) in the OpenCV camera of a world camera (same placement as
    `viewpoint_in_object_frame`): x_cam = R x_obj + t, x_obj in the rig frame."""
    return c2w_to_Rt(camera_in_object_frame(c2w_world, obj_centre, yaw_deg))


def _scene_camera(rng, cfg: SceneSetConfig, obj_centre: np.ndarray, yaw: float, spread: float = 0.3):
    """Camera eye and look-at target: the object seen from a random viewpoint, off-centre by
    up to `spread` of the half-width of the view (1: the object's centre at the border)."""
    theta, phi, gamma = random_viewpoint(rng, cfg)
    eye = obj_centre + yaw_matrix(yaw) @ camera_position(theta, phi, gamma)
    # Shift the look-at point across the image plane so the object sits off-centre.
    centred = look_at_c2w(eye, obj_centre)
    reach = spread * gamma * np.tan(np.deg2rad(cfg.fov_deg) / 2)
    target = obj_centre + centred[:3, :2] @ rng.uniform(-reach, reach, 2)
    return eye, target


def _make_room_test(cfg: SceneSetConfig, count: int, out_dir: Path, object_urdf: str, effects: CameraEffects,
                    stream: int, name: str, description: str, room, annotate, min_visible: float,
                    min_pixels: int, spread: float, whole_view: tuple[int, float],
                    assets: Assets = TRAIN_ASSETS, occluder_share: float = 0.35) -> None:
    """A test set of the object in rooms, a few camera views a room, partly occluded; exact
    visible boxes. `room(rng, builder, obj_centre)` builds a room and returns its lighting;
    the object's whole silhouette is rendered alone at `whole_view` (size, fov) for the visible
    share; `annotate(lighting, whole, visible_fraction, occluded)` gives the annotation's fields
    beyond the box and pose, in the set's order."""
    rng = rng_for(cfg.seed, stream)
    coco = CocoBuilder(info={"description": description})
    k = set_intrinsics(cfg).opencv_matrix().tolist()
    with atomic_dir(out_dir) as tmp, Simulator(object_urdf) as sim, Simulator(object_urdf) as alone:
        builder = SceneBuilder(sim, exclude=object_urdf, scale=cfg.scale, assets=assets)
        bar = tqdm(total=count, desc=f"test {name}", unit="image")
        i = attempts = 0
        while i < count:
            attempts += 1
            if attempts > 20 * count:
                raise RuntimeError(f"{name} test set: too few usable views; check the scene parameters")
            obj_centre = np.array([*(rng.uniform(-0.8, 0.8, 2) * cfg.scale), sim.resting_height])
            yaw = float(rng.uniform(0, 360))
            lighting = room(rng, builder, obj_centre)
            sim.set_object_pose(obj_centre, yaw)
            alone.set_object_pose(obj_centre, yaw)
            for _ in range(3):  # a few camera views per room
                if i >= count:
                    break
                eye, target = _scene_camera(rng, cfg, obj_centre, yaw, spread)
                occluder = rng.random() < occluder_share
                if occluder:
                    builder.place_occluder(rng, eye, obj_centre)
                c2w = look_at_c2w(eye, target)
                out = render_lit(sim, c2w, cfg.size, cfg.fov_deg, lighting)
                silhouette_light = lighting if isinstance(lighting, Lighting) else lighting[0]
                whole = alone.render_world(c2w, *whole_view, silhouette_light)["seg"] == alone.object_id
                visible = out["seg"] == sim.object_id
                if occluder:
                    sim.remove(builder.bodies.pop())
                if whole.sum() < min_pixels or visible.sum() < max(min_pixels, min_visible * whole.sum()):
                    continue
                theta, phi, gamma = viewpoint_in_object_frame(c2w, obj_centre, yaw)
                image, mask = f"images/{i:05d}.png", f"masks/{i:05d}.png"
                write_png(tmp / image, effects.apply(out["rgb"], rng))
                write_png(tmp / mask, visible.astype(np.uint8) * 255)
                image_id = coco.add_image(image, cfg.size, cfg.size, mask_file=mask, K=k)
                coco.add_annotation(image_id, mask_to_box(visible), theta, phi, gamma,
                                    **annotate(lighting, whole, float(visible.sum() / whole.sum()), bool(occluder)),
                                    **pose_fields(*object_to_camera(c2w, obj_centre, yaw)))
                i += 1
                bar.update(1)
        bar.close()
        coco.write(tmp / "annotations.json")


def make_scenes_test(cfg: SceneSetConfig, count: int, out_dir: Path, object_urdf: str,
                     effects: CameraEffects, min_visible: float = 0.4, min_pixels: int = 30) -> None:
    """The object in cluttered rooms, off-centre and partly occluded; exact visible boxes."""
    _make_room_test(cfg, count, out_dir, object_urdf, effects, STREAM_TEST_SCENES, "scenes",
                    "drwlc scenes test set: exact ground truth",
                    room=lambda rng, builder, centre: builder.build_room(rng, keep_clear=centre),
                    annotate=lambda lighting, whole, share, occluded: {
                        "visible_fraction": share, "amodal_bbox": mask_to_box(whole),
                        "occluded_by_distractor": occluded},
                    min_visible=min_visible, min_pixels=min_pixels, spread=0.3, whole_view=(cfg.size, cfg.fov_deg))


def wide_view(size: int, fov_deg: float) -> tuple[int, float]:
    """A view twice as wide with the same focal length: its centre is the original view, so
    the object's whole silhouette shows even where it leaves the original frame."""
    return 2 * size, float(np.degrees(2 * np.arctan(2 * np.tan(np.radians(fov_deg) / 2))))


def make_shadows_test(cfg: SceneSetConfig, count: int, out_dir: Path, object_urdf: str, effects: CameraEffects,
                      min_visible: float = 0.4, min_pixels: int = 30, spread: float = 1.0) -> None:
    """The object in harsh rooms (see the module docstring); exact visible boxes. The visible
    share counts the silhouette outside the frame too (a wide view of the same camera)."""
    def room(rng, builder, centre):
        builder.build_room(rng, keep_clear=centre, patterned_floor=True)
        return builder.harsh_lighting(rng)

    _make_room_test(cfg, count, out_dir, object_urdf, effects, STREAM_TEST_SHADOWS, "shadows",
                    "drwlc shadows test set: exact ground truth, harsh light", room=room,
                    annotate=lambda lighting, whole, share, occluded: {
                        "visible_fraction": share, "occluded_by_distractor": occluded,
                        "light_elevation_deg": float(np.degrees(np.arcsin(lighting.direction[2])))},
                    min_visible=min_visible, min_pixels=min_pixels, spread=spread,
                    whole_view=wide_view(cfg.size, cfg.fov_deg))


def make_rooms_heldout_test(cfg: SceneSetConfig, count: int, out_dir: Path, object_urdf: str,
                            min_visible: float = 0.4, min_pixels: int = 30) -> None:
    """The object in rooms built only from the evaluation part of the split (`EVAL_ASSETS`): other
    furniture, distractors and textures (scikit-image's texture photos among them), the evaluation
    light models with cast shadows, and the evaluation camera effects; partly occluded in some,
    anywhere in the frame. Exact visible boxes, as `scenes`."""
    from drwlc.effects import EvalCameraEffects

    _make_room_test(cfg, count, out_dir, object_urdf, EvalCameraEffects(), STREAM_TEST_ROOMS_HELDOUT,
                    "rooms_heldout", "drwlc rooms_heldout test set: exact ground truth, evaluation-only assets",
                    room=lambda rng, builder, centre: builder.build_room(rng, keep_clear=centre),
                    annotate=lambda lighting, whole, share, occluded: {
                        "visible_fraction": share, "occluded_by_distractor": occluded},
                    min_visible=min_visible, min_pixels=min_pixels, spread=0.6,
                    whole_view=wide_view(cfg.size, cfg.fov_deg), assets=EVAL_ASSETS, occluder_share=0.4)


def run_backgrounds(cfg: BackgroundsConfig, capture, rig, out) -> None:
    """The backgrounds stage: generate pybullet rooms sized to the rig (its transforms.json `rig`,
    `drwlc.poses.rig_geometry`), or import a folder of photos."""
    if cfg.source == "simulate":
        geometry = SceneSetConfig(size=cfg.size, fov_deg=capture.fov_deg, radius=rig_geometry(rig)[0], seed=cfg.seed)
        make_backgrounds(geometry, cfg.count, Path(out), capture.object, cfg.effects)
    else:
        import_backgrounds(Path(cfg.folder), Path(out))


def import_backgrounds(folder: Path, out_dir: Path) -> None:
    """Copy a user's photos (any size) as PNG; unreadable files stop the stage, naming them."""
    from drwlc.io import read_rgb

    files = list_images(folder, "background folder")
    with atomic_dir(out_dir) as tmp:
        for i, path in enumerate(tqdm(files, desc="import backgrounds", unit="image")):
            write_png(tmp / f"{i:05d}.png", read_rgb(path))
