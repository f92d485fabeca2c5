"""transforms.json: a capture's cameras, as NeRF-synthetic, nerfstudio and instant-ngp write them.

The rig's own file is NeRF-synthetic style (`camera_angle_x`, `frames[].file_path`,
`frames[].transform_matrix` camera-to-world in the OpenGL convention), each frame also with its
`theta`, `phi`, `gamma` (`write_transforms`, `read_transforms`); the capture stage records the
rig's radius there (`rig_geometry`). A user's capture states its camera the way nerfstudio
and instant-ngp write it (`frame_camera`): ``fl_x, fl_y, cx, cy, w, h`` (NeRF pixel
convention) and optionally OpenCV's ``k1, k2, p1, p2, k3`` distortion, globally or per frame
(a frame's own keys win), or a field of view ``camera_angle_x`` (and ``camera_angle_y``) with
the principal point at the centre.
"""

from __future__ import annotations

import json
import math
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from drwlc.core.errors import InputError
from drwlc.core.io import atomic_write_text, read_json
from drwlc.formats.camera_file import read_distortion
from drwlc.geometry.intrinsics import FrameCamera, Intrinsics
from drwlc.geometry.pose6d import check_rotation
from drwlc.geometry.viewpoint import c2w_to_viewpoint


@dataclass
class Frame:
    """One camera of a capture: image path (relative to the capture folder) and pose."""

    file_path: str
    c2w: np.ndarray  # (4, 4)

    @property
    def viewpoint(self) -> tuple[float, float, float]:
        t, p, g = c2w_to_viewpoint(self.c2w)
        return float(t), float(p), float(g)


@dataclass
class Transforms:
    """A NeRF-synthetic style transforms.json: horizontal field of view and frames."""

    camera_angle_x: float  # radians, as in the NeRF format
    frames: list[Frame]

    @property
    def fov_deg(self) -> float:
        return math.degrees(self.camera_angle_x)

    def c2w(self) -> np.ndarray:
        return np.stack([f.c2w for f in self.frames])


def write_transforms(path: str | os.PathLike, transforms: Transforms, extra: dict | None = None) -> None:
    """Write transforms.json atomically; each frame also carries theta, phi, gamma."""
    frames = []
    for f in transforms.frames:
        theta, phi, gamma = f.viewpoint
        frames.append({"file_path": f.file_path, "transform_matrix": np.asarray(f.c2w).tolist(),
                       "theta": theta, "phi": phi, "gamma": gamma})
    doc = {"camera_angle_x": transforms.camera_angle_x, **(extra or {}), "frames": frames}
    atomic_write_text(path, json.dumps(doc, indent=1))


def read_transforms(path: str | os.PathLike, check_images: bool = True) -> Transforms:
    """Read and validate a transforms.json; raise InputError naming the problem.

    `file_path` entries are resolved relative to the file's folder; a missing
    extension is tried as .png (the NeRF-synthetic habit).
    """
    path = Path(path)
    doc = read_json(path, "transforms.json")
    if not isinstance(doc, dict):
        raise InputError(f"{path}: expected a JSON object with camera_angle_x and frames")
    if "camera_angle_x" not in doc:
        raise InputError(f"{path}: missing field camera_angle_x")
    fov = doc["camera_angle_x"]
    if not isinstance(fov, (int, float)) or not (0.0 < fov < math.pi):
        raise InputError(f"{path}: camera_angle_x={fov!r} must be a number of radians in (0, pi)")
    return Transforms(camera_angle_x=float(fov), frames=read_frames(path, doc, check_images))


def read_capture_transforms(path: str | os.PathLike) -> tuple[dict, list[Frame]]:
    """A user's transforms.json (nerfstudio / instant-ngp): the parsed document and its
    frames, checked as `read_transforms` checks them, with no demand on the intrinsics'
    fields (`frame_camera` reads those, globally or per frame)."""
    path = Path(path)
    doc = read_json(path, "transforms.json")
    if not isinstance(doc, dict):
        raise InputError(f"{path}: expected a JSON object with frames")
    return doc, read_frames(path, doc)


def read_frames(path: Path, doc: dict, check_images: bool = True) -> list[Frame]:
    """The frames of a transforms.json document `doc` read from `path`: each one's
    file_path (resolved against the file's folder when `check_images`) and its
    camera-to-world transform_matrix (4 x 4, or 3 x 4 with the last row implied)."""
    frames_doc = doc.get("frames")
    if not isinstance(frames_doc, list) or not frames_doc:
        raise InputError(f"{path}: missing or empty field frames")
    frames = []
    for i, fr in enumerate(frames_doc):
        where = f"{path}: frames[{i}]"
        if not isinstance(fr, dict) or "file_path" not in fr:
            raise InputError(f"{where}: missing file_path")
        if "transform_matrix" not in fr:
            raise InputError(f"{where} ({fr['file_path']}): missing transform_matrix")
        try:
            m = np.asarray(fr["transform_matrix"], dtype=np.float64)
        except (TypeError, ValueError):
            raise InputError(f"{where}: transform_matrix is not a numeric matrix") from None
        if m.shape == (3, 4):
            m = np.vstack([m, [0, 0, 0, 1]])
        if m.shape != (4, 4):
            raise InputError(f"{where}: transform_matrix has shape {m.shape}, expected 4x4")
        check_rotation(m, where)
        file_path = str(fr["file_path"])
        if check_images:
            file_path = _resolve_image(path.parent, file_path, where)
        frames.append(Frame(file_path=file_path, c2w=m))
    return frames


def rig_geometry(transforms_path: str | os.PathLike) -> tuple[float, float]:
    """(radius, fov_deg) of a rig capture's transforms.json: the rig radius the capture stage
    resolved and recorded (`rig_radius`), or the median camera distance of its frames where it
    is absent, and its horizontal field of view. Every stage after the capture reads the rig's
    size here rather than re-deriving it from params."""
    path = Path(transforms_path)
    transforms = read_transforms(path, check_images=False)
    radius = read_json(path, "transforms.json").get("rig_radius")
    if isinstance(radius, bool) or not isinstance(radius, (int, float)) or not radius > 0:
        radius = float(np.median([f.viewpoint[2] for f in transforms.frames]))
    return float(radius), transforms.fov_deg


def _resolve_image(root: Path, file_path: str, where: str) -> str:
    candidates = [file_path] if Path(file_path).suffix else [file_path, file_path + ".png"]
    for c in candidates:
        if (root / c).is_file():
            return c
    raise InputError(f"{where}: image {root / file_path} not found")
def frame_camera(doc: dict, frame: dict, width: int, height: int, where: str) -> FrameCamera:
    """The camera of one frame of a nerfstudio / instant-ngp transforms.json (`doc`, the frame's
    entry `frame`) whose image is `width` x `height`; see the module docstring for the keys.

    Intrinsics stated for another image size of the same shape (a downscaled copy, as
    nerfstudio's images_2 folders) are scaled to the image; another shape, missing
    intrinsics, or numbers that are not a camera's are an InputError naming `where`.
    """
    def value(key):
        return frame.get(key, doc.get(key))

    distortion = read_distortion(value, where)  # the lens model first: a fisheye is refused before its numbers
    w, h = value("w"), value("h")
    for name, v in (("w", w), ("h", h)):
        if v is not None and (isinstance(v, bool) or not isinstance(v, (int, float)) or not v >= 1):
            raise InputError(f"{where}: {name}={v!r} must be a positive number of pixels")
    w, h = float(w or width), float(h or height)
    fx, fy = value("fl_x"), value("fl_y")
    if fx is None and fy is None:
        fx, fy = _focals_from_angles(value("camera_angle_x"), value("camera_angle_y"), w, h, where)
    fx, fy = (fy if fx is None else fx), (fx if fy is None else fy)  # one focal given: square pixels
    cx, cy = value("cx"), value("cy")
    intr = Intrinsics(int(round(w)), int(round(h)), _number(fx, "fl_x", where), _number(fy, "fl_y", where),
                      w / 2.0 if cx is None else _number(cx, "cx", where),
                      h / 2.0 if cy is None else _number(cy, "cy", where))
    intr.check(where)
    if (intr.width, intr.height) != (width, height):
        if abs(width * intr.height - height * intr.width) > max(intr.width, intr.height):
            raise InputError(f"{where}: intrinsics are for a {intr.width}x{intr.height} image, the image is "
                             f"{width}x{height} (another shape)")
        intr = intr.scaled(width / intr.width, height / intr.height)
        intr = Intrinsics(width, height, intr.fx, intr.fy, intr.cx, intr.cy)
    return FrameCamera(intr, distortion)


def _focals_from_angles(ax, ay, w: float, h: float, where: str) -> tuple[float | None, float | None]:
    """(fx, fy) of the fields of view camera_angle_x / camera_angle_y (radians) across a w x h
    image; one missing: the other's (square pixels); both missing: an InputError."""
    if ax is None and ay is None:
        raise InputError(f"{where}: no intrinsics: needs fl_x, fl_y, cx, cy, w, h or camera_angle_x "
                         f"(in the file or in the frame)")
    for name, v in (("camera_angle_x", ax), ("camera_angle_y", ay)):
        if v is not None and (isinstance(v, bool) or not isinstance(v, (int, float)) or not 0 < v < math.pi):
            raise InputError(f"{where}: {name}={v!r} must be a number of radians in (0, pi)")
    fx = 0.5 * w / math.tan(ax / 2.0) if ax is not None else None
    fy = 0.5 * h / math.tan(ay / 2.0) if ay is not None else None
    return fx, fy


def _number(v, name: str, where: str) -> float:
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
        raise InputError(f"{where}: {name}={v!r} must be a finite number")
    return float(v)
