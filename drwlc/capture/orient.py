"""Orientation, centre and scale of a capture whose world is arbitrary (structure from motion,
a pose tool's own axes): the similarity that puts it in the rig frame of `drwlc.geometry`.

* Up: the normal of the plane the camera centres spread in (the smallest principal axis of
  the centres), its sign the side the cameras' own up vectors point to. A person walks around
  the table, so the centres lie near a plane (or a few stacked loops) whatever the camera's
  roll; the mean camera up vector instead tilts toward the object when the photos look down on
  it from one side more than another (a half circle at 45 degrees of elevation tilts it by
  about 30 degrees), and a phone held in portrait turns it by 90. The cameras' up vectors are
  trusted only for the sign, where a majority is enough.
* Azimuth: theta = 0 toward the first frame's camera (frames in file-name order), so the
  frame depends on the capture's own geometry alone: the same photos in any world give the
  same viewpoints. A capture already upright with its first camera at theta = 0 keeps its axes.
* Centre: the point nearest every camera's optical axis (`drwlc.geometry.viewpoint.common_centre`),
  the point the person aimed at.
* Scale: as given (`capture.scale`, metres a unit of the capture), or the median camera
  distance set to the rig radius.

`orientation` returns the similarity; `apply` moves c2w matrices (and points) with it.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from drwlc.core.errors import InputError
from drwlc.geometry.pose6d import GL_TO_CV
from drwlc.geometry.viewpoint import common_centre

LINE_RATIO = 0.05   # second principal spread / first below this: the cameras lie on one line
FLAT_RATIO = 0.85   # smallest / middle spread above this: no plane stands out (up from the cameras' up vectors)


@dataclass(frozen=True)
class Similarity:
    """x_rig = scale * rotation @ (x - centre), the capture's world to the rig frame."""

    rotation: np.ndarray  # (3, 3)
    centre: np.ndarray    # (3,), capture units
    scale: float          # rig units a capture unit

    def points(self, x: np.ndarray) -> np.ndarray:
        """Points (..., 3) of the capture's world in the rig frame."""
        return self.scale * (np.asarray(x, dtype=np.float64) - self.centre) @ self.rotation.T

    def c2w(self, c2ws: np.ndarray) -> np.ndarray:
        """Camera-to-world matrices (..., 4, 4) of the capture's world in the rig frame (rotation
        rows stay orthonormal: the scale moves the centres only)."""
        c2ws = np.asarray(c2ws, dtype=np.float64)
        out = c2ws.copy()
        out[..., :3, :3] = self.rotation @ c2ws[..., :3, :3]
        out[..., :3, 3] = self.points(c2ws[..., :3, 3])
        return out

    def to_dict(self) -> dict:
        return {"rotation": self.rotation.tolist(), "centre": self.centre.tolist(), "scale": self.scale}


def up_axis(c2ws: np.ndarray, where: str) -> tuple[np.ndarray, str]:
    """The capture's up direction (unit 3-vector) from its cameras (module docstring) and how it
    was found ("camera plane" or "camera up vectors"); InputError when the cameras lie on a line."""
    centres = c2ws[:, :3, 3]
    spread = np.linalg.svd(centres - centres.mean(0), full_matrices=False)
    s, axes = spread[1], spread[2]
    if s[0] <= 0 or s[1] < LINE_RATIO * s[0]:
        raise InputError(f"{where}: the cameras all lie on one line (spread {s[1] / max(s[0], 1e-12):.3f} of its "
                         "length across it): walk around the object, not past it")
    mean_up = c2ws[:, :3, 1].mean(0)
    if s[2] > FLAT_RATIO * s[1]:  # the centres fill a ball: no plane to trust, the up vectors decide
        if np.linalg.norm(mean_up) < 1e-6:
            raise InputError(f"{where}: the cameras show no up direction (no plane of camera centres and no common "
                             "up vector); photograph around the object, camera upright")
        return mean_up / np.linalg.norm(mean_up), "camera up vectors"
    normal = axes[2]
    return (normal if normal @ mean_up >= 0 else -normal), "camera plane"


def rotation_to_z(up: np.ndarray) -> np.ndarray:
    """The smallest rotation taking the unit vector `up` to +z."""
    z = np.array([0.0, 0.0, 1.0])
    v, c = np.cross(up, z), float(up @ z)
    if np.linalg.norm(v) < 1e-12:
        return np.eye(3) if c > 0 else np.diag([1.0, -1.0, -1.0])
    k = np.array([[0, -v[2], v[1]], [v[2], 0, -v[0]], [-v[1], v[0], 0]])
    return np.eye(3) + k + k @ k / (1.0 + c)


def orientation(c2ws: np.ndarray, scale: float | None = None, radius: float = 1.3,
                where: str = "capture", given_up: np.ndarray | None = None) -> tuple[Similarity, dict]:
    """The similarity taking a capture's cameras (c2w (N, 4, 4), OpenGL axes, any world) to the
    rig frame (module docstring): z up, theta = 0 toward the first camera, the origin where the
    cameras look, and `scale` metres a capture unit (None: the median camera distance becomes
    `radius`). Returns it and a report (how up was found, the cameras' spread about the point
    they look at). `given_up` (a vector of the capture's world): that up instead of the cameras'
    (the table's normal, `drwlc.capture.photos`)."""
    c2ws = np.asarray(c2ws, dtype=np.float64)
    if len(c2ws) < 3:
        raise InputError(f"{where}: {len(c2ws)} cameras; orientation needs at least 3")
    up, method = up_axis(c2ws, where)
    camera_up = up
    if given_up is not None:
        up, method = np.asarray(given_up, dtype=np.float64) / np.linalg.norm(given_up), "given"
    rot = rotation_to_z(up)
    centre, miss = common_centre(c2ws)
    first = rot @ (c2ws[0, :3, 3] - centre)
    if np.hypot(first[0], first[1]) < 1e-9 * max(np.linalg.norm(first), 1e-12):  # first camera on the axis
        first = rot @ c2ws[0, :3, 0]
        azimuth = np.arctan2(-first[0], first[1])
    else:
        azimuth = np.arctan2(first[1], first[0])
    c, s = np.cos(-azimuth), np.sin(-azimuth)
    rot = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]]) @ rot
    distances = np.linalg.norm(c2ws[:, :3, 3] - centre, axis=1)
    median = float(np.median(distances))
    if not median > 0:
        raise InputError(f"{where}: the cameras do not surround a point they look at")
    k = float(scale) if scale is not None else radius / median
    report = {"up_from": method, "up_in_capture": up.tolist(), "centre_in_capture": centre.tolist(),
              "up_to_cameras_deg": float(np.degrees(np.arccos(np.clip(up @ camera_up, -1.0, 1.0)))),
              "scale": k, "median_distance": median * k,
              "axis_miss_median": float(np.median(miss[np.isfinite(miss)]) * k) if np.isfinite(miss).any() else None}
    return Similarity(rot, centre, k), report


def aimed(c2w: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The camera at `c2w`'s centre turned to look at the origin, its roll kept (its up the old up
    made perpendicular to the new axis): (its c2w, the rotation taking the old camera's axes to
    the new one's in OpenCV's convention, for `drwlc.geometry.intrinsics.remap_to_camera`). A
    hand-held photo aims near, not at, the object; the rig's cameras look at its centre."""
    c2w = np.asarray(c2w, dtype=np.float64)
    position = c2w[:3, 3]
    back = position / np.linalg.norm(position)
    up = c2w[:3, 1] - (c2w[:3, 1] @ back) * back
    if np.linalg.norm(up) < 1e-9:  # the old camera looked across the new axis: keep its right instead
        up = np.cross(back, c2w[:3, 0])
    up /= np.linalg.norm(up)
    out = np.eye(4)
    out[:3, 0], out[:3, 1], out[:3, 2], out[:3, 3] = np.cross(up, back), up, back, position
    return out, GL_TO_CV @ out[:3, :3].T @ c2w[:3, :3] @ GL_TO_CV
