"""How a test set frames the object: its viewpoints, cameras and exact poses.

Each annotation carries the exact 6-DoF pose, ``R`` (9 numbers, row by row) and ``t`` (3,
scene units) of the object (rig frame) in the OpenCV camera (`pose_fields`), and each image
its intrinsics ``K`` (3 x 3, OpenCV's integer pixel centres, `Intrinsics.opencv_matrix`).
"""

from __future__ import annotations

import numpy as np

from drwlc.geometry.intrinsics import Intrinsics
from drwlc.geometry.pose6d import c2w_to_Rt
from drwlc.geometry.viewpoint import c2w_to_viewpoint, camera_position, look_at_c2w
from drwlc.sim.rooms import SceneSetConfig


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


def scene_camera(rng, cfg: SceneSetConfig, obj_centre: np.ndarray, yaw: float, spread: float = 0.3):
    """Camera eye and look-at target: the object seen from a random viewpoint, off-centre by
    up to `spread` of the half-width of the view (1: the object's centre at the border)."""
    theta, phi, gamma = random_viewpoint(rng, cfg)
    eye = obj_centre + yaw_matrix(yaw) @ camera_position(theta, phi, gamma)
    # Shift the look-at point across the image plane so the object sits off-centre.
    centred = look_at_c2w(eye, obj_centre)
    reach = spread * gamma * np.tan(np.deg2rad(cfg.fov_deg) / 2)
    target = obj_centre + centred[:3, :2] @ rng.uniform(-reach, reach, 2)
    return eye, target


def wide_view(size: int, fov_deg: float) -> tuple[int, float]:
    """A view twice as wide with the same focal length: its centre is the original view, so
    the object's whole silhouette shows even where it leaves the original frame."""
    return 2 * size, float(np.degrees(2 * np.arctan(2 * np.tan(np.radians(fov_deg) / 2))))
