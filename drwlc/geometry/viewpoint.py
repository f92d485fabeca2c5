"""The viewpoint convention, owned here and imported everywhere else.

A viewpoint is (theta, phi, gamma) about the rig centre, which is the origin:

* theta: azimuth in degrees in [0, 360), in the xy plane from +x toward +y;
* phi: elevation in degrees in [0, 90] (`PHI_MAX`), from the xy plane toward +z;
* gamma: the camera's distance from the origin in scene units.

The camera sits at gamma * (cos phi cos theta, cos phi sin theta, sin phi) and looks
at the origin. Camera-to-world matrices follow the NeRF / OpenGL convention: the
camera looks down its -z axis, +x is image right and +y is image up. The camera's
+x axis is the azimuth tangent (-sin theta, cos theta, 0), which is defined at every
elevation, so the pole (phi = 90) has a well-defined up vector and theta stays
meaningful there: it becomes the roll of the top view.

Functions accept numpy arrays or torch tensors (the torch path is differentiable,
so a pose can be optimised through a renderer) and broadcast over leading axes.
The full 6-DoF pose built on a viewpoint is `drwlc.geometry.pose6d`'s.
"""

from __future__ import annotations

import sys
from typing import Sequence

import numpy as np

PHI_MAX = 90.0  # the highest elevation: the top view
RIG_LOOP_ELEVATIONS = (0.0, 30.0, 60.0)
RIG_LOOP_CAMERAS = 16
RIG_TOP_CAMERAS = 4


def _torch_of(x):
    """torch when `x` is a tensor, else None. torch is not imported for it: a process that never
    loaded torch holds no tensor, and the stages that draw with numpy alone start 3 s sooner."""
    torch = sys.modules.get("torch")
    return torch if torch is not None and isinstance(x, torch.Tensor) else None


def array_module(x):
    return _torch_of(x) or np


def wrap_theta(theta):
    """Map azimuths in degrees to [0, 360)."""
    return array_module(theta).remainder(theta, 360.0)


def angle_error(pred, true, periodic: bool = True):
    """Absolute angle error in degrees; wrap-aware (min(|d|, 360 - |d|)) when periodic."""
    lib = array_module(pred)
    d = lib.abs(pred - true)
    if not periodic:
        return d
    d = wrap_theta(d)
    return lib.minimum(d, 360.0 - d)


def camera_position(theta, phi, gamma):
    """Camera centre(s) (..., 3) for viewpoints in degrees and scene units."""
    lib = array_module(theta)
    t, p = lib.deg2rad(theta), lib.deg2rad(phi)
    return lib.stack(
        [gamma * lib.cos(p) * lib.cos(t), gamma * lib.cos(p) * lib.sin(t), gamma * lib.sin(p)], -1
    )


def _broadcast(*xs):
    torch = _torch_of(xs[0])
    if torch is not None:
        return torch.broadcast_tensors(*(torch.as_tensor(x, dtype=xs[0].dtype) for x in xs))
    return np.broadcast_arrays(*(np.asarray(x, dtype=np.float64) for x in xs))


def viewpoint_to_c2w(theta, phi, gamma):
    """Camera-to-world matrices (..., 4, 4) looking at the origin (OpenGL axes)."""
    lib = array_module(theta)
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
    lib = array_module(c2w)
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


# The rig radius the scene-unit defaults were set for (the demo racecar's rig): the NeRF's near
# plane, box margin and initial density, the rooms' layout. A rig of another radius scales them
# by rig radius / REFERENCE_RADIUS, so an object of any size is fitted and placed as the racecar is.
REFERENCE_RADIUS = 1.3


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
