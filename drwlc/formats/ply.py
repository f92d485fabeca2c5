"""The object's surface mesh and PLY files: what ADD measures and BOP's models hold."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from drwlc.core.errors import InputError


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
        """The mask (H, W) bool of the mesh seen with pose (R, t) and `intr` (`drwlc.geometry`):
        triangles filled at `supersample` x the resolution, a pixel set when at least half of it
        is covered. Triangles with a corner behind the camera are left out."""
        import cv2

        from drwlc.geometry.pose6d import project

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


def write_ply(path, mesh: ObjectMesh) -> None:
    """Write a mesh as binary PLY (vertices and triangles only) atomically."""
    from drwlc.core.io import atomic_write_bytes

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


def write_point_cloud(path, points: np.ndarray, colours: np.ndarray | None = None) -> None:
    """A coloured point cloud (N, 3) as ASCII PLY (vertices only: any viewer, COLMAP, MeshLab
    or Blender opens it), written atomically."""
    from drwlc.core.io import atomic_write_text

    points = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    header = ["ply", "format ascii 1.0", f"element vertex {len(points)}", "property float x", "property float y",
              "property float z"]
    if colours is not None:
        header += ["property uchar red", "property uchar green", "property uchar blue"]
    rows = [" ".join(f"{v:.6f}" for v in p) for p in points]
    if colours is not None:
        rows = [f"{r} {c[0]} {c[1]} {c[2]}" for r, c in zip(rows, np.asarray(colours, dtype=np.uint8).reshape(-1, 3))]
    atomic_write_text(path, "\n".join(header + ["end_header"] + rows) + "\n")
