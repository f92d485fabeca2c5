"""The object's surface mesh, exported from its URDF: what ADD measures and BOP's models hold.

pybullet loads the URDF exactly as the capture simulator does (`drwlc.sim.Simulator`: base at
the origin, identity orientation) and reports every link's visual shapes
(`getVisualShapeData`): mesh files with their scale, or boxes, spheres, cylinders and capsules.
Each shape is placed at its link's world frame times its local visual frame, and the whole is
shifted by ``-Simulator.center`` into the rig frame of `drwlc.poses` (the object frame of every
R, t in this project). Vertices are in scene units (metres for pybullet_data objects); mesh I/O
is trimesh's.

`ObjectMesh` carries the vertices and faces, the diameter (the largest distance between two
vertices, as BOP's ``models_info.json``), the axis-aligned bounds and `model_points(n)`, points
spread evenly over the surface for the ADD metrics (`drwlc.metrics`).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from drwlc.errors import InputError

# pybullet's geometry types (pybullet.GEOM_*), named here so the module reads without pybullet.
GEOM_SPHERE, GEOM_BOX, GEOM_CYLINDER, GEOM_MESH, GEOM_PLANE, GEOM_CAPSULE = 2, 3, 4, 5, 6, 7


@dataclass(frozen=True)
class ObjectMesh:
    """A triangle mesh of the object in the rig frame, scene units."""

    vertices: np.ndarray  # (V, 3) float64
    faces: np.ndarray  # (F, 3) int64 indices into vertices
    _diameter: list = field(default_factory=list, repr=False, compare=False)  # computed once

    @property
    def bounds(self) -> np.ndarray:
        """(2, 3): the minimum and maximum corner of the vertices' axis-aligned box."""
        return np.stack([self.vertices.min(0), self.vertices.max(0)])

    @property
    def extents(self) -> np.ndarray:
        """(3,): the size of the axis-aligned box along x, y, z."""
        lo, hi = self.bounds
        return hi - lo

    @property
    def diameter(self) -> float:
        """The largest distance between any two vertices (over the convex hull's vertices)."""
        if not self._diameter:
            from scipy.spatial import ConvexHull
            from scipy.spatial.distance import pdist

            pts = np.unique(self.vertices, axis=0)
            try:
                pts = pts[ConvexHull(pts).vertices]
            except Exception:  # flat or degenerate: all vertices (still exact, only slower)
                pass
            self._diameter.append(float(pdist(pts).max()) if len(pts) > 1 else 0.0)
        return self._diameter[0]

    def areas(self) -> np.ndarray:
        """(F,): the area of each triangle."""
        a, b, c = (self.vertices[self.faces[:, k]] for k in range(3))
        return 0.5 * np.linalg.norm(np.cross(b - a, c - a), axis=-1)

    def model_points(self, n: int = 2000, seed: int = 0) -> np.ndarray:
        """(n, 3) points spread evenly over the surface (area-weighted triangles, uniform inside
        each), the same for the same n and seed: the points ADD averages over."""
        if n < 1:
            raise ValueError(f"model_points: n={n} must be positive")
        rng = np.random.default_rng(seed)
        areas = self.areas()
        if areas.sum() <= 0:
            return self.vertices[rng.integers(len(self.vertices), size=n)]
        tri = rng.choice(len(self.faces), size=n, p=areas / areas.sum())
        r1, r2 = rng.random(n), rng.random(n)
        s = np.sqrt(r1)
        w = np.stack([1.0 - s, s * (1.0 - r2), s * r2], -1)
        corners = self.vertices[self.faces[tri]]  # (n, 3, 3)
        return (w[..., None] * corners).sum(1)

    def silhouette(self, r, t, intr, supersample: int = 4) -> np.ndarray:
        """The mask (H, W) bool of the mesh seen with pose (R, t) and `intr` (`drwlc.poses`):
        triangles filled at `supersample` x the resolution, a pixel set when at least half of it
        is covered. Triangles with a corner behind the camera are left out."""
        import cv2

        from drwlc.poses import project

        cam = self.vertices @ np.asarray(r, dtype=np.float64).T + np.asarray(t, dtype=np.float64)
        keep = (cam[self.faces][..., 2] > 1e-9).all(-1)
        uv = project(cam, intr.scaled(supersample))
        img = np.zeros((intr.height * supersample, intr.width * supersample), np.uint8)
        # cv2 puts pixel centres at integers, 4 fractional bits.
        corners = np.round((uv - 0.5) * 16).astype(np.int32)[self.faces[keep]]
        for tri in corners:
            cv2.fillConvexPoly(img, tri, 1, lineType=cv2.LINE_8, shift=4)
        return img.reshape(intr.height, supersample, intr.width, supersample).mean((1, 3)) >= 0.5

    def scaled(self, factor: float) -> "ObjectMesh":
        """The same mesh in other units (e.g. 1000: metres to millimetres)."""
        return ObjectMesh(self.vertices * float(factor), self.faces.copy())

    def to_trimesh(self):
        import trimesh

        return trimesh.Trimesh(vertices=self.vertices, faces=self.faces, process=False)


def _shape_mesh(shape, urdf_dir: Path | None, where: str):
    """A trimesh of one visual shape in its own local frame."""
    import trimesh

    geom, dims, filename = shape[2], shape[3], shape[4]
    if geom == GEOM_MESH:
        name = filename.decode() if isinstance(filename, bytes) else str(filename)
        path = Path(name)
        if not path.is_absolute() and urdf_dir is not None:
            path = urdf_dir / path
        if not path.is_file():
            raise InputError(f"{where}: mesh file {name} not found")
        try:
            loaded = trimesh.load(str(path), force="mesh")
        except Exception as e:  # trimesh raises many kinds for formats it cannot read
            raise InputError(f"{where}: trimesh cannot read mesh {path.name} ({type(e).__name__})") from None
        if not isinstance(loaded, trimesh.Trimesh) or len(loaded.faces) == 0:
            raise InputError(f"{where}: mesh {path.name} has no triangles")
        mesh = trimesh.Trimesh(vertices=np.asarray(loaded.vertices) * np.asarray(dims[:3], dtype=np.float64),
                               faces=np.asarray(loaded.faces), process=False)
    elif geom == GEOM_BOX:
        mesh = trimesh.creation.box(extents=list(dims[:3]))
    elif geom == GEOM_SPHERE:
        mesh = trimesh.creation.icosphere(subdivisions=3, radius=float(dims[0]))
    elif geom == GEOM_CYLINDER:
        mesh = trimesh.creation.cylinder(radius=float(dims[1]), height=float(dims[0]), sections=48)
    elif geom == GEOM_CAPSULE:
        mesh = trimesh.creation.capsule(height=float(dims[0]), radius=float(dims[1]), count=[24, 24])
    else:
        raise InputError(f"{where}: visual geometry type {geom} (pybullet) has no surface to export")
    return mesh


def _is_empty(shape) -> bool:
    """True for a primitive shape of zero size (its dimensions are all it has)."""
    geom, dims = shape[2], np.asarray(shape[3], dtype=np.float64)
    sizes = {GEOM_BOX: dims[:3], GEOM_SPHERE: dims[:1], GEOM_CYLINDER: dims[:2], GEOM_CAPSULE: dims[:2]}.get(geom)
    return sizes is not None and bool((sizes <= 0).any())


def _matrix(position, orientation) -> np.ndarray:
    import pybullet

    m = np.eye(4)
    m[:3, :3] = np.asarray(pybullet.getMatrixFromQuaternion(orientation), dtype=np.float64).reshape(3, 3)
    m[:3, 3] = position
    return m


def _link_frame(client: int, body: int, link: int) -> np.ndarray:
    """World (4, 4) of a link's URDF frame (the frame its visual origins are given in)."""
    import pybullet

    if link >= 0:
        state = pybullet.getLinkState(body, link, computeForwardKinematics=True, physicsClientId=client)
        return _matrix(state[4], state[5])
    pos, orn = pybullet.getBasePositionAndOrientation(body, physicsClientId=client)  # the base's inertial frame
    info = pybullet.getDynamicsInfo(body, -1, physicsClientId=client)
    inv_pos, inv_orn = pybullet.invertTransform(info[3], info[4])
    return _matrix(*pybullet.multiplyTransforms(pos, orn, inv_pos, inv_orn))


def body_mesh(client: int, body: int, origin, where: str = "object", urdf_dir: Path | None = None) -> ObjectMesh:
    """The visual surface of a loaded body, in world coordinates minus `origin` (its rig centre)."""
    import pybullet
    import trimesh

    parts = []
    for shape in pybullet.getVisualShapeData(body, physicsClientId=client):
        link = int(shape[1])
        if _is_empty(shape):
            continue  # a zero-size primitive (laikago's toes) draws nothing; trimesh would give NaN vertices
        local = _shape_mesh(shape, urdf_dir, where)
        world = _link_frame(client, body, link) @ _matrix(shape[5], shape[6])
        v = np.asarray(local.vertices, dtype=np.float64) @ world[:3, :3].T + world[:3, 3]
        parts.append((v - np.asarray(origin, dtype=np.float64), np.asarray(local.faces, dtype=np.int64)))
    if not parts:
        raise InputError(f"{where}: the URDF has no visual shapes to export")
    vertices, faces, offset = [], [], 0
    for v, f in parts:
        vertices.append(v)
        faces.append(f + offset)
        offset += len(v)
    merged = trimesh.Trimesh(vertices=np.concatenate(vertices), faces=np.concatenate(faces), process=False)
    merged.merge_vertices(merge_tex=True, merge_norm=True)
    return ObjectMesh(np.asarray(merged.vertices, dtype=np.float64), np.asarray(merged.faces, dtype=np.int64))


def object_mesh(object_urdf: str) -> ObjectMesh:
    """The object's mesh in the rig frame, metres (scene units), as the simulator loads it."""
    from drwlc.sim import Simulator

    urdf_dir = Path(object_urdf).parent if Path(object_urdf).is_file() else None
    with Simulator(object_urdf) as sim:
        return body_mesh(sim.client, sim.object_id, sim.center, f"object {object_urdf!r}", urdf_dir)


def write_ply(path, mesh: ObjectMesh) -> None:
    """Write a mesh as binary PLY (vertices and triangles only) atomically."""
    from drwlc.io import atomic_write_bytes

    data = mesh.to_trimesh().export(file_type="ply", encoding="binary", include_attributes=False)
    atomic_write_bytes(path, data)


def read_ply(path) -> ObjectMesh:
    """Read a PLY mesh (any trimesh reads); InputError naming the file otherwise."""
    import trimesh

    path = Path(path)
    if not path.is_file():
        raise InputError(f"{path}: mesh file not found")
    try:
        m = trimesh.load(str(path), force="mesh", process=False)
    except Exception as e:
        raise InputError(f"{path}: not a readable mesh ({type(e).__name__})") from None
    if not isinstance(m, trimesh.Trimesh) or len(m.faces) == 0:
        raise InputError(f"{path}: mesh has no triangles")
    return ObjectMesh(np.asarray(m.vertices, dtype=np.float64), np.asarray(m.faces, dtype=np.int64))
