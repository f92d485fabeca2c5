"""Every source of appearance, split into a training part and an evaluation part, in one place.

DESIGN.md, "Training and evaluation data never share a source": the training part dresses
Checking's backgrounds (and the in-house `scenes` and `shadows` test sets, which predate the
split), the evaluation part only the held-out test sets (`rooms_heldout`, `photos`).
tests/test_assets_split.py keeps the two disjoint. Distractors are never the object itself
(`same_object`: the same URDF file name, or a URDF that draws any of the object's visual meshes).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pybullet_data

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
TRAIN_CAMERA_EFFECTS = ("exposure", "white_balance", "blur", "noise")  # `drwlc.sim.effects.CameraEffects`

# EVALUATION part: only the held-out test sets (`rooms_heldout`, `photos`) are built from it;
# no training input may use it. Photographs shipped inside Python packages (scikit-image's
# `skimage.data`) are evaluation-only by rule: the texture photos dress the held-out rooms, the
# scene photos are the `photos` set's backgrounds (`drwlc.testsets.photos`).
EVAL_TEXTURES = ["colors16.png", "laikago/laikago_tex.jpg", "quadruped/t-motor.jpg", "heightmaps/Maze.png"]
EVAL_PACKAGE_TEXTURES = ["brick.png", "grass.png", "gravel.png"]  # skimage.data, evaluation only
EVAL_FURNITURE = [("bicycle/bike.urdf", 0.35), ("husky/husky.urdf", 0.7), ("cartpole.urdf", 0.6)]
# (mini_cheetah and laikago take a second or more to load: too slow for a room a few views;
# pr2_gripper draws r2d2's finger meshes, a training distractor)
EVAL_DISTRACTORS = [("block.urdf", 2.0), ("franka_panda/panda.urdf", 0.25),
                    ("husky/husky.urdf", 0.25), ("cartpole.urdf", 0.2)] + \
                   [(f"random_urdfs/{i:03d}/{i:03d}.urdf", 2.5) for i in range(500, 560, 4)]
EVAL_LIGHTS = ("coloured", "two_lights", "dim")    # `eval_lighting`: none of them the room light
EVAL_CAMERA_EFFECTS = ("jpeg", "vignette", "tone_curve",
                       "chromatic_aberration")  # `drwlc.sim.effects.EvalCameraEffects`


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
