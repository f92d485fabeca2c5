"""Full 6-DoF pose: rotations, the object-to-camera (R, t), and its viewpoint, roll and pixel.

A detection's full pose (refinement, BOP files, ADD metrics) is the object-to-camera transform
(R, t), x_cam = R x_obj + t, in the OpenCV camera (x right, y down, z forward), with the
image's `drwlc.geometry.intrinsics.Intrinsics`. It is made of (theta, phi, gamma)
(`drwlc.geometry.viewpoint`) plus an in-plane `roll` and the pixel (u, v) where the object's
centre (the origin) projects. The viewpoint is the one seen along the ray through (u, v): an
object off the optical axis keeps the viewpoint it would have if the camera turned to centre
it (`pose_to_Rt` documents the construction), so a detection's (theta, phi, gamma) means the
same anywhere in the image.
"""

from __future__ import annotations

import numpy as np

from drwlc.core.errors import InputError
from drwlc.geometry.intrinsics import Intrinsics
from drwlc.geometry.viewpoint import c2w_to_viewpoint, viewpoint_to_c2w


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
