"""The viewpoint convention, owned here and imported everywhere else.

A viewpoint is (theta, phi, gamma) about the rig centre, which is the origin:

* theta: azimuth in degrees in [0, 360), in the xy plane from +x toward +y;
* phi: elevation in degrees in [0, 90], from the xy plane toward +z;
* gamma: the camera's distance from the origin in scene units.

The camera sits at gamma * (cos phi cos theta, cos phi sin theta, sin phi) and looks
at the origin. Camera-to-world matrices follow the NeRF / OpenGL convention: the
camera looks down its -z axis, +x is image right and +y is image up. The camera's
+x axis is the azimuth tangent (-sin theta, cos theta, 0), which is defined at every
elevation, so the pole (phi = 90) has a well-defined up vector and theta stays
meaningful there: it becomes the roll of the top view.

Functions accept numpy arrays or torch tensors (the torch path is differentiable,
so a pose can be optimised through a renderer) and broadcast over leading axes.

Full 6-DoF pose (refinement, BOP files, ADD metrics) is the object-to-camera transform
(R, t), x_cam = R x_obj + t, in the OpenCV camera (x right, y down, z forward), with the
image's `Intrinsics`. It is made of (theta, phi, gamma) plus an in-plane `roll` and the
pixel (u, v) where the object's centre (the origin) projects. The viewpoint is the one
seen along the ray through (u, v): an object off the optical axis keeps the viewpoint
it would have if the camera turned to centre it (`pose_to_Rt` documents the construction),
so a detection's (theta, phi, gamma) means the same anywhere in the image.
"""

from __future__ import annotations

import json
import math
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Sequence

import numpy as np
import torch

from drwlc.errors import InputError
from drwlc.io import atomic_write_text, read_json

RIG_LOOP_ELEVATIONS = (0.0, 30.0, 60.0)
RIG_LOOP_CAMERAS = 16
RIG_TOP_CAMERAS = 4


def _lib(x):
    return torch if isinstance(x, torch.Tensor) else np


def wrap_theta(theta):
    """Map azimuths in degrees to [0, 360)."""
    return _lib(theta).remainder(theta, 360.0)


def angle_error(pred, true, periodic: bool = True):
    """Absolute angle error in degrees; wrap-aware (min(|d|, 360 - |d|)) when periodic."""
    lib = _lib(pred)
    d = lib.abs(pred - true)
    if not periodic:
        return d
    d = wrap_theta(d)
    return lib.minimum(d, 360.0 - d)


# capture.symmetry's value for an object that looks the same from every azimuth (a bottle).
CONTINUOUS = "continuous"


def symmetry_period(symmetry) -> float | None:
    """The azimuth period in degrees of a declared symmetry about the object's up axis (z):
    360 / n for n-fold, 0 for ``"continuous"``, None for none (null or 1)."""
    if symmetry is None or symmetry == 1:
        return None
    if symmetry == CONTINUOUS:
        return 0.0
    return 360.0 / int(symmetry)


def check_symmetry(symmetry, where: str) -> None:
    """InputError unless `symmetry` is null, an integer n >= 1 (n-fold) or "continuous"."""
    if symmetry is None or symmetry == CONTINUOUS:
        return
    if isinstance(symmetry, bool) or not isinstance(symmetry, int) or not 1 <= symmetry <= 360:
        raise InputError(f"{where}={symmetry!r} must be null, an integer n in [1, 360] (n-fold symmetry "
                         f"about the object's up axis) or {CONTINUOUS}")


def symmetric_theta_error(pred, true, symmetry):
    """Azimuth error in degrees modulo the object's symmetry (`symmetry_period`): the least
    wrap-aware error over the turns about z that leave the object unchanged; plain
    `angle_error` without a symmetry, 0 for a continuous one."""
    period = symmetry_period(symmetry)
    if period is None:
        return angle_error(pred, true)
    lib = _lib(pred)
    if period == 0.0:
        return lib.zeros_like(lib.abs(pred - true))
    d = lib.remainder(lib.abs(pred - true), period)
    return lib.minimum(d, period - d)


def camera_position(theta, phi, gamma):
    """Camera centre(s) (..., 3) for viewpoints in degrees and scene units."""
    lib = _lib(theta)
    t, p = lib.deg2rad(theta), lib.deg2rad(phi)
    return lib.stack(
        [gamma * lib.cos(p) * lib.cos(t), gamma * lib.cos(p) * lib.sin(t), gamma * lib.sin(p)], -1
    )


def _broadcast(*xs):
    if isinstance(xs[0], torch.Tensor):
        return torch.broadcast_tensors(*(torch.as_tensor(x, dtype=xs[0].dtype) for x in xs))
    return np.broadcast_arrays(*(np.asarray(x, dtype=np.float64) for x in xs))


def viewpoint_to_c2w(theta, phi, gamma):
    """Camera-to-world matrices (..., 4, 4) looking at the origin (OpenGL axes)."""
    lib = _lib(theta)
    theta, phi, gamma = _broadcast(theta, phi, gamma)
    ct, st = lib.cos(lib.deg2rad(theta)), lib.sin(lib.deg2rad(theta))
    cp, sp = lib.cos(lib.deg2rad(phi)), lib.sin(lib.deg2rad(phi))
    zero, one = lib.zeros_like(ct), lib.ones_like(ct)
    # Columns: right = azimuth tangent, up = back x right, back = unit camera position.
    rows = [
        [-st, -sp * ct, cp * ct, gamma * cp * ct],
        [ct, -sp * st, cp * st, gamma * cp * st],
        [zero, cp, sp, gamma * sp],
        [zero, zero, zero, one],
    ]
    return lib.stack([lib.stack(r, -1) for r in rows], -2)


def c2w_to_viewpoint(c2w):
    """(theta, phi, gamma) of camera-to-world matrices (..., 4, 4) or (..., 3, 4).

    Azimuth comes from the camera position; at the pole, where the position gives
    no azimuth, it comes from the camera's +x axis, matching `viewpoint_to_c2w`.
    """
    lib = _lib(c2w)
    pos = c2w[..., :3, 3]
    gamma = lib.sqrt((pos**2).sum(-1))
    s = lib.clip(pos[..., 2] / lib.clip(gamma, 1e-12, None), -1.0, 1.0)
    phi = lib.rad2deg(lib.arcsin(s))
    horizontal = lib.sqrt(pos[..., 0] ** 2 + pos[..., 1] ** 2)
    theta_pos = lib.rad2deg(lib.arctan2(pos[..., 1], pos[..., 0]))
    right = c2w[..., :3, 0]
    theta_axis = lib.rad2deg(lib.arctan2(-right[..., 0], right[..., 1]))
    near_pole = horizontal < 1e-6 * lib.clip(gamma, 1e-12, None)
    theta = lib.where(near_pole, theta_axis, theta_pos)
    return wrap_theta(theta), phi, gamma


def rig_viewpoints(radius: float, top_elevation: float = 90.0,
                   loop_elevations: Sequence[float] = RIG_LOOP_ELEVATIONS,
                   loop_cameras: int = RIG_LOOP_CAMERAS, top_cameras: int = RIG_TOP_CAMERAS) -> np.ndarray:
    """The capture rig's viewpoints, (N, 3) rows of (theta, phi, gamma).

    Three loops 30 degrees of elevation apart with 16 cameras each (22.5 degrees of
    azimuth apart) and a top ring of 4 cameras 90 degrees apart: 52 views.
    """
    rows = [(i * 360.0 / loop_cameras, phi, radius) for phi in loop_elevations for i in range(loop_cameras)]
    rows += [(i * 360.0 / top_cameras, top_elevation, radius) for i in range(top_cameras)]
    return np.asarray(rows, dtype=np.float64)


def common_centre(c2w: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Least-squares point nearest to every camera's optical axis (c2w (N, 4, 4), OpenGL axes),
    and each axis' distance to it (inf for a camera that has the point behind it)."""
    o = c2w[:, :3, 3]
    a = -c2w[:, :3, 2]
    a = a / np.linalg.norm(a, axis=1, keepdims=True)
    proj = np.eye(3)[None] - a[:, :, None] * a[:, None, :]
    p = np.linalg.lstsq(proj.sum(0), (proj @ o[:, :, None]).sum(0)[:, 0], rcond=None)[0]
    off = p - o
    along = (off * a).sum(1)
    dist = np.linalg.norm(off - along[:, None] * a, axis=1)
    dist = np.where(along > 0, dist, np.inf)  # behind the camera: not looked at
    return p, dist


def focal_from_fov(fov_deg: float, width: int) -> float:
    """Focal length in pixels for a horizontal field of view in degrees."""
    return 0.5 * width / math.tan(math.radians(fov_deg) / 2.0)


@dataclass(frozen=True)
class Intrinsics:
    """Pinhole intrinsics in pixels for an image of `width` x `height`.

    Pixel (i, j) spans [i, i + 1) x [j, j + 1): its centre is (i + 0.5, j + 0.5), and a
    camera point (X, Y, Z) (OpenCV axes) lands at u = fx X / Z + cx, v = fy Y / Z + cy.
    OpenCV and BOP put pixel centres at integers: their principal point is cx - 0.5,
    cy - 0.5 (`opencv_matrix`).
    """

    width: int
    height: int
    fx: float
    fy: float
    cx: float
    cy: float

    @classmethod
    def from_fov(cls, size, fov_deg: float) -> "Intrinsics":
        """`size` is an int (square) or (width, height); `fov_deg` is the horizontal field of view."""
        width, height = (size, size) if isinstance(size, int) else (int(size[0]), int(size[1]))
        f = focal_from_fov(fov_deg, width)
        return cls(width, height, f, f, width / 2.0, height / 2.0)

    def matrix(self) -> np.ndarray:
        """K (3, 3) in this project's continuous pixel coordinates."""
        return np.array([[self.fx, 0.0, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]])

    def opencv_matrix(self) -> np.ndarray:
        """K (3, 3) with OpenCV's / BOP's integer pixel centres."""
        k = self.matrix()
        k[0, 2] -= 0.5
        k[1, 2] -= 0.5
        return k

    def scaled(self, sx: float, sy: float | None = None) -> "Intrinsics":
        """The same camera for the image resized by (sx, sy) (continuous coordinates scale exactly)."""
        sy = sx if sy is None else sy
        return Intrinsics(int(round(self.width * sx)), int(round(self.height * sy)), self.fx * sx, self.fy * sy,
                          self.cx * sx, self.cy * sy)

    def check(self, where: str = "intrinsics") -> None:
        """InputError unless the numbers describe a camera (positive size and focal, finite centre)."""
        for name in ("fx", "fy", "cx", "cy"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
                raise InputError(f"{where}: {name}={v!r} must be a finite number of pixels")
        if self.fx <= 0 or self.fy <= 0:
            raise InputError(f"{where}: fx={self.fx}, fy={self.fy} must be positive")
        for name in ("width", "height"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int) or v < 1:
                raise InputError(f"{where}: {name}={v!r} must be a positive integer")

    def check_image(self, width: int, height: int, where: str = "intrinsics") -> None:
        """InputError unless these intrinsics were made for a `width` x `height` image."""
        if (int(width), int(height)) != (self.width, self.height):
            raise InputError(f"{where}: intrinsics are for a {self.width}x{self.height} image, "
                             f"the image is {width}x{height}")


def skew(a) -> np.ndarray:
    """Cross-product matrices (..., 3, 3) of vectors (..., 3): skew(a) @ b = a x b."""
    a = np.asarray(a, dtype=np.float64)
    if a.ndim == 1:  # one vector: no batched stacking
        return np.array([[0.0, -a[2], a[1]], [a[2], 0.0, -a[0]], [-a[1], a[0], 0.0]])
    x, y, z = a[..., 0], a[..., 1], a[..., 2]
    zero = np.zeros_like(x)
    return np.stack([np.stack([zero, -z, y], -1), np.stack([z, zero, -x], -1), np.stack([-y, x, zero], -1)], -2)


def rotation_about(axis, angle_rad) -> np.ndarray:
    """Rotation matrices (..., 3, 3) by `angle_rad` about unit `axis` (..., 3) (Rodrigues)."""
    angle = np.asarray(angle_rad, dtype=np.float64)[..., None, None]
    k = skew(axis)
    eye = np.broadcast_to(np.eye(3), k.shape)
    return eye + np.sin(angle) * k + (1.0 - np.cos(angle)) * (k @ k)


def so3_exp(omega) -> np.ndarray:
    """Rotation matrices (..., 3, 3) of rotation vectors `omega` (..., 3) (axis x angle, radians)."""
    omega = np.asarray(omega, dtype=np.float64)
    if omega.ndim == 1:  # one rotation: Rodrigues without the batched stacking (refinement's hot loop)
        angle = float(np.sqrt(omega @ omega))
        if angle < 1e-12:
            return np.eye(3)
        x, y, z = omega / angle
        k = np.array([[0.0, -z, y], [z, 0.0, -x], [-y, x, 0.0]])
        return np.eye(3) + np.sin(angle) * k + (1.0 - np.cos(angle)) * (k @ k)
    angle = np.linalg.norm(omega, axis=-1)
    axis = omega / np.where(angle > 1e-12, angle, 1.0)[..., None]
    return rotation_about(axis, angle)


def rotation_error_deg(r_pred, r_true) -> np.ndarray:
    """Geodesic angle (degrees) between rotation matrices (..., 3, 3)."""
    rel = np.swapaxes(np.asarray(r_pred, dtype=np.float64), -1, -2) @ np.asarray(r_true, dtype=np.float64)
    cos = (np.trace(rel, axis1=-2, axis2=-1) - 1.0) / 2.0
    return np.degrees(np.arccos(np.clip(cos, -1.0, 1.0)))


def symmetric_rotation_error_deg(r_pred, r_true, symmetry) -> np.ndarray:
    """Geodesic angle (degrees) between rotations (..., 3, 3) modulo the object's symmetry about
    its z axis (`symmetry_period`): the least error over the object's turns that leave it
    unchanged, R_true Rz(k period); for a continuous symmetry the angle between the two poses'
    z axes (the least over every turn about z). Plain `rotation_error_deg` without a symmetry."""
    period = symmetry_period(symmetry)
    r_pred, r_true = np.asarray(r_pred, dtype=np.float64), np.asarray(r_true, dtype=np.float64)
    if period is None:
        return rotation_error_deg(r_pred, r_true)
    if period == 0.0:
        cos = (r_pred[..., :, 2] * r_true[..., :, 2]).sum(-1)
        return np.degrees(np.arccos(np.clip(cos, -1.0, 1.0)))
    turns = [rotation_about(np.array([0.0, 0.0, 1.0]), np.radians(k * period)) for k in range(int(round(360 / period)))]
    return np.min([rotation_error_deg(r_pred, r_true @ turn) for turn in turns], axis=0)


# OpenGL camera axes (x right, y up, looking down -z) to OpenCV's (x right, y down, z forward).
GL_TO_CV = np.diag([1.0, -1.0, -1.0])


def c2w_to_Rt(c2w) -> tuple[np.ndarray, np.ndarray]:
    """Object-to-camera (R (..., 3, 3), t (..., 3)), OpenCV camera, of OpenGL camera-to-object
    matrices (..., 4, 4) (the NeRF convention `viewpoint_to_c2w` returns)."""
    c2w = np.asarray(c2w, dtype=np.float64)
    rot_cv = c2w[..., :3, :3] @ GL_TO_CV
    r = np.swapaxes(rot_cv, -1, -2)
    t = -(r @ c2w[..., :3, 3:4])[..., 0]
    return r, t


def Rt_to_c2w(r, t) -> np.ndarray:
    """The OpenGL camera-to-object matrices (..., 4, 4) of object-to-camera (R, t) (OpenCV)."""
    r, t = np.asarray(r, dtype=np.float64), np.asarray(t, dtype=np.float64)
    c2w = np.zeros(r.shape[:-2] + (4, 4))
    rt = np.swapaxes(r, -1, -2)
    c2w[..., :3, :3] = rt @ GL_TO_CV
    c2w[..., :3, 3] = -(rt @ t[..., None])[..., 0]
    c2w[..., 3, 3] = 1.0
    return c2w


def pixel_ray(u, v, intr: Intrinsics) -> np.ndarray:
    """Unit camera-space (OpenCV) directions (..., 3) through continuous pixel positions (u, v)."""
    u, v = np.broadcast_arrays(np.asarray(u, dtype=np.float64), np.asarray(v, dtype=np.float64))
    d = np.stack([(u - intr.cx) / intr.fx, (v - intr.cy) / intr.fy, np.ones_like(u)], -1)
    return d / np.linalg.norm(d, axis=-1, keepdims=True)


def project(points, intr: Intrinsics) -> np.ndarray:
    """Continuous pixel positions (..., 2) of camera-space (OpenCV) points (..., 3) with Z > 0."""
    p = np.asarray(points, dtype=np.float64)
    return np.stack([intr.fx * p[..., 0] / p[..., 2] + intr.cx, intr.fy * p[..., 1] / p[..., 2] + intr.cy], -1)


def axis_to_ray(ray) -> np.ndarray:
    """The smallest rotations (..., 3, 3) taking the optical axis (0, 0, 1) to unit `ray` (..., 3)
    (Z > 0): how a camera that centres the object turns into the real one."""
    ray = np.asarray(ray, dtype=np.float64)
    if ray.ndim == 1:  # one ray (refinement's hot loop)
        s = float(np.hypot(ray[0], ray[1]))
        return so3_exp(np.array([-ray[1], ray[0], 0.0]) * (np.arctan2(s, ray[2]) / s)) if s > 1e-12 else np.eye(3)
    axis = np.stack([-ray[..., 1], ray[..., 0], np.zeros_like(ray[..., 0])], -1)  # (0, 0, 1) x ray
    s = np.linalg.norm(axis, axis=-1)
    angle = np.arctan2(s, ray[..., 2])
    return rotation_about(axis / np.where(s > 1e-12, s, 1.0)[..., None], angle)


def _roll(roll_deg) -> np.ndarray:
    return rotation_about(np.array([0.0, 0.0, 1.0]), np.radians(np.asarray(roll_deg, dtype=np.float64)))


def pose_to_Rt(theta, phi, gamma, roll, u, v, intr: Intrinsics) -> tuple[np.ndarray, np.ndarray]:
    """The object-to-camera (R (..., 3, 3), t (..., 3)) of a detection's 6-DoF pose.

    Built in three steps, each a rotation of the camera about its own centre:

    1. the centred camera of `viewpoint_to_c2w(theta, phi, gamma)`, which looks at the
       object's centre down its optical axis: t = (0, 0, gamma);
    2. `roll` degrees about the optical axis, positive turning the image of the object
       from +x (right) toward +y (down), i.e. clockwise on screen;
    3. the smallest rotation taking the optical axis onto the ray through pixel (u, v)
       (`axis_to_ray`): the object's centre then projects to (u, v), at distance gamma.

    So (theta, phi, gamma) is the viewpoint seen along the ray through the object's centre,
    whatever its place in the image.
    """
    r0, _ = c2w_to_Rt(viewpoint_to_c2w(theta, phi, gamma))
    ray = pixel_ray(u, v, intr)
    q = axis_to_ray(ray)
    r = q @ _roll(roll) @ r0
    t = np.asarray(gamma, dtype=np.float64)[..., None] * ray
    return r, t


def roll_of(r: np.ndarray, t: np.ndarray) -> tuple[float, np.ndarray]:
    """The roll (radians) of one pose (R (3, 3), t (3,)), as `Rt_to_pose` gives it (in degrees),
    and its derivative (3,) with respect to a rotation step R' = exp([omega]) R.

    Roll 0 means the object's z axis, seen from the camera turned to centre the object, points
    straight up in the image: roll = atan2(z_x, -z_y) of that axis in the centred camera."""
    q = axis_to_ray(t / np.linalg.norm(t))
    z = q.T @ r[:, 2]
    dz = -q.T @ skew(r[:, 2])  # d z / d omega
    n = z[0] * z[0] + z[1] * z[1]
    roll = float(np.arctan2(z[0], -z[1]))
    return roll, (-z[1] * dz[0] + z[0] * dz[1]) / max(n, 1e-12)


def pole_closeness(r: np.ndarray, t: np.ndarray) -> float:
    """How near one pose (R (3, 3), t (3,)) is to the top view, in [0, 1]: the squared cosine of
    the angle between the object's z axis and the ray to it (1 at the pole, where roll and theta
    turn the image alike and `roll_of` is undefined; 0 at a side view)."""
    z = axis_to_ray(t / np.linalg.norm(t)).T @ r[:, 2]
    return float(np.clip(z[2] * z[2], 0.0, 1.0))


def Rt_to_pose(r, t, intr: Intrinsics) -> dict:
    """The inverse of `pose_to_Rt`: {theta, phi, gamma, roll, u, v} (numpy arrays) of (R, t).

    At the pole (phi = 90, the camera straight above the object) theta and roll turn the
    image about the same axis; there roll is 0 and theta carries the whole turn, as it does
    in `viewpoint_to_c2w` (theta becomes the roll of the top view).
    """
    r, t = np.asarray(r, dtype=np.float64), np.asarray(t, dtype=np.float64)
    gamma = np.linalg.norm(t, axis=-1)
    ray = t / gamma[..., None]
    uv = project(ray, intr)
    r1 = np.swapaxes(axis_to_ray(ray), -1, -2) @ r  # the centred, rolled camera
    theta, phi, _ = c2w_to_viewpoint(Rt_to_c2w(r1, np.stack([np.zeros_like(gamma)] * 2 + [gamma], -1)))
    r0, _ = c2w_to_Rt(viewpoint_to_c2w(theta, phi, gamma))
    m = r1 @ np.swapaxes(r0, -1, -2)  # = the roll about the optical axis
    roll = np.degrees(np.arctan2(m[..., 1, 0], m[..., 0, 0]))
    return {"theta": theta, "phi": phi, "gamma": gamma, "roll": roll, "u": uv[..., 0], "v": uv[..., 1]}


def check_rotation(matrix: np.ndarray, where: str, tol: float = 1e-3) -> None:
    """Raise InputError unless the upper-left 3x3 of `matrix` is a proper rotation."""
    r = np.asarray(matrix, dtype=np.float64)[:3, :3]
    if not np.all(np.isfinite(r)):
        raise InputError(f"{where}: transform_matrix has non-finite entries")
    if np.abs(r.T @ r - np.eye(3)).max() > tol or abs(np.linalg.det(r) - 1.0) > tol:
        raise InputError(f"{where}: transform_matrix is not a rotation (R^T R != I or det != 1)")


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
    fields (`drwlc.camera.frame_intrinsics` reads those, globally or per frame)."""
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


# The rig radius the scene-unit defaults were set for (the demo racecar's rig): the NeRF's near
# plane, box margin and initial density, the rooms' layout. A rig of another radius scales them
# by rig radius / REFERENCE_RADIUS, so an object of any size is fitted and placed as the racecar is.
REFERENCE_RADIUS = 1.3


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


def look_at_c2w(eye, target) -> np.ndarray:
    """Camera-to-world (4, 4) at `eye` looking at `target`, keeping world +z up in the image.

    Straight down (no horizontal offset) the right axis falls back to +y x back, so the
    matrix is always defined.
    """
    eye, target = np.asarray(eye, dtype=np.float64), np.asarray(target, dtype=np.float64)
    back = eye - target
    back /= np.linalg.norm(back)
    right = np.cross([0.0, 0.0, 1.0], back)
    if np.linalg.norm(right) < 1e-9:
        right = np.cross([0.0, 1.0, 0.0], back)
    right /= np.linalg.norm(right)
    up = np.cross(back, right)
    c2w = np.eye(4)
    c2w[:3, 0], c2w[:3, 1], c2w[:3, 2], c2w[:3, 3] = right, up, back, eye
    return c2w
