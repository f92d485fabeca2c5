"""The capture simulator: the true object rendered by pybullet's CPU renderer.

It is the only source of exact ground truth (segmentation masks, and so boxes) in
the project: the rig capture, the held-out views and the test sets are drawn with it.
Poses are in the rig frame of `drwlc.geometry` (origin at the rig centre, the centre of
the object's axis-aligned bounding box); the simulator shifts them into pybullet's
world where the object is loaded at its base position.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pybullet
import pybullet_data

from drwlc.core.errors import InputError
from drwlc.geometry.viewpoint import viewpoint_to_c2w

NEAR, FAR = 0.02, 20.0
FLOOR_SLACK = 0.05  # share of its height an object's box may reach below the floor it stands on


@dataclass
class Lighting:
    """pybullet TinyRenderer lighting; `direction` is a world vector toward the light."""

    direction: tuple[float, float, float] = (0.6, 0.4, 1.0)
    color: tuple[float, float, float] = (1.0, 1.0, 1.0)
    ambient: float = 0.6
    diffuse: float = 0.35
    specular: float = 0.05
    shadow: bool = True

    def kwargs(self) -> dict:
        return dict(lightDirection=list(self.direction), lightColor=list(self.color),
                    lightAmbientCoeff=self.ambient, lightDiffuseCoeff=self.diffuse,
                    lightSpecularCoeff=self.specular, shadow=int(self.shadow))


def body_aabb(client: int, body: int) -> tuple[np.ndarray, np.ndarray]:
    """Axis-aligned bounding box of a body over all its links."""
    lo, hi = np.full(3, np.inf), np.full(3, -np.inf)
    for link in range(-1, pybullet.getNumJoints(body, physicsClientId=client)):
        a, b = pybullet.getAABB(body, link, physicsClientId=client)
        lo, hi = np.minimum(lo, a), np.maximum(hi, b)
    return lo, hi


def view_matrix(c2w_world: np.ndarray) -> list[float]:
    """pybullet's column-major view matrix from an OpenGL camera-to-world matrix."""
    return np.linalg.inv(c2w_world).T.reshape(-1).tolist()


def projection_matrix(fov_deg: float, size: int) -> list[float]:
    """Square-image projection with pixel centres at (i + 0.5, j + 0.5).

    TinyRenderer samples pixel (i, j) at pinhole coordinates (i, j + 1); a half-pixel
    shift of the principal point (column-major entries 8 and 9) moves it to the pixel
    centre, the convention of NeRF ray generation, so renders and rays agree.
    For a square image the vertical and horizontal field of view are the same.
    """
    m = list(pybullet.computeProjectionMatrixFOV(fov_deg, 1.0, NEAR, FAR))
    m[8] += 1.0 / size
    m[9] += 1.0 / size
    return m


class Simulator:
    """A pybullet DIRECT world holding the object; use as a context manager.

    `object_urdf` is a path inside pybullet_data (the demo racecar,
    `drwlc.capture.config.DEFAULT_OBJECT`) or a file path.
    """

    def __init__(self, object_urdf: str, lighting: Lighting | None = None):
        self.client = pybullet.connect(pybullet.DIRECT)
        pybullet.setAdditionalSearchPath(pybullet_data.getDataPath(), physicsClientId=self.client)
        try:
            self.object_id = pybullet.loadURDF(object_urdf, [0, 0, 0], [0, 0, 0, 1],
                                               physicsClientId=self.client)
        except pybullet.error:
            pybullet.disconnect(self.client)
            raise InputError(f"object {object_urdf!r}: pybullet cannot load this URDF") from None
        lo, hi = body_aabb(self.client, self.object_id)
        self.center = (lo + hi) / 2.0
        self.extent = hi - lo
        self.lighting = lighting or Lighting()

    @property
    def bounding_radius(self) -> float:
        """The radius of the object's bounding sphere about the rig centre (half its box's diagonal)."""
        return float(np.linalg.norm(self.extent) / 2.0)

    @property
    def resting_height(self) -> float:
        """The height of the rig centre above a floor at z = 0 the object stands on: where the
        URDF puts it (the racecar's wheels touch z = 0) unless its box reaches below the floor
        by more than FLOOR_SLACK of its height (a robot whose base link is its body, legs
        below), then lifted so that its lowest point touches the floor."""
        bottom = float(self.center[2] - self.extent[2] / 2.0)
        if bottom >= -FLOOR_SLACK * float(self.extent[2]):
            return float(self.center[2])
        return float(self.extent[2] / 2.0)

    def close(self) -> None:
        if self.client is not None:
            pybullet.disconnect(self.client)
            self.client = None

    def __enter__(self) -> "Simulator":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def load(self, urdf: str, position, orientation=(0, 0, 0, 1), scale: float = 1.0,
             rgba=None, texture: int | None = None) -> int:
        """Add a scene body (ground, table, distractor) and optionally recolour it."""
        body = pybullet.loadURDF(urdf, list(position), list(orientation), globalScaling=scale,
                                 useFixedBase=True, physicsClientId=self.client)
        for link in range(-1, pybullet.getNumJoints(body, physicsClientId=self.client)):
            kw = {}
            if rgba is not None:
                kw["rgbaColor"] = list(rgba)
            if texture is not None:
                kw["textureUniqueId"] = texture
            if kw:
                pybullet.changeVisualShape(body, link, physicsClientId=self.client, **kw)
        return body

    def remove(self, body: int) -> None:
        pybullet.removeBody(body, physicsClientId=self.client)

    def set_object_pose(self, position, yaw_deg: float = 0.0) -> None:
        """Place the object so that its rig centre is at `position`, rotated by yaw about z."""
        q = pybullet.getQuaternionFromEuler([0, 0, np.deg2rad(yaw_deg)])
        rot = np.asarray(pybullet.getMatrixFromQuaternion(q)).reshape(3, 3)
        base = np.asarray(position, dtype=np.float64) - rot @ self.center
        pybullet.resetBasePositionAndOrientation(self.object_id, base.tolist(), q,
                                                 physicsClientId=self.client)

    def render_world(self, c2w_world: np.ndarray, size: int, fov_deg: float,
                     lighting: Lighting | None = None) -> dict:
        """Render from a camera in pybullet's world frame.

        Returns rgb (H, W, 3) uint8, seg (H, W) int body ids (-1 for backdrop) and
        depth (H, W) float distance along the view axis.
        """
        w, h, rgba, zbuf, seg = pybullet.getCameraImage(
            size, size, view_matrix(c2w_world), projection_matrix(fov_deg, size),
            renderer=pybullet.ER_TINY_RENDERER, physicsClientId=self.client,
            **(lighting or self.lighting).kwargs())
        rgb = np.asarray(rgba, dtype=np.uint8).reshape(h, w, 4)[..., :3].copy()
        seg = np.asarray(seg, dtype=np.int64).reshape(h, w)
        seg = np.where(seg >= 0, seg & ((1 << 24) - 1), -1)
        z = np.asarray(zbuf, dtype=np.float64).reshape(h, w)
        depth = FAR * NEAR / (FAR - (FAR - NEAR) * z)
        return {"rgb": rgb, "seg": seg, "depth": depth}

    def render(self, c2w: np.ndarray, size: int, fov_deg: float,
               lighting: Lighting | None = None) -> dict:
        """Render from a camera in the rig frame; adds `mask` (bool) of the object's pixels."""
        c2w_world = np.array(c2w, dtype=np.float64)
        c2w_world[:3, 3] += self.center
        out = self.render_world(c2w_world, size, fov_deg, lighting)
        out["mask"] = out["seg"] == self.object_id
        return out

    def render_viewpoints(self, viewpoints: np.ndarray, size: int, fov_deg: float,
                          lighting: Lighting | None = None) -> tuple[np.ndarray, np.ndarray]:
        """Render (N, 3) viewpoints: rgb (N, H, W, 3) uint8 and mask (N, H, W) bool."""
        vp = np.asarray(viewpoints, dtype=np.float64).reshape(-1, 3)
        c2ws = viewpoint_to_c2w(vp[:, 0], vp[:, 1], vp[:, 2])
        rgbs, masks = [], []
        for c2w in c2ws:
            out = self.render(c2w, size, fov_deg, lighting)
            rgbs.append(out["rgb"])
            masks.append(out["mask"])
        return np.stack(rgbs), np.stack(masks)
