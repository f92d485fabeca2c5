"""The object's surface mesh exported from its URDF through pybullet (`drwlc.formats.ply.ObjectMesh`)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from drwlc.core.errors import InputError
from drwlc.formats.ply import ObjectMesh

# pybullet's geometry types (pybullet.GEOM_*), named here so the module reads without pybullet.
GEOM_SPHERE, GEOM_BOX, GEOM_CYLINDER, GEOM_MESH, GEOM_PLANE, GEOM_CAPSULE = 2, 3, 4, 5, 6, 7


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
    from drwlc.sim.simulator import Simulator

    urdf_dir = Path(object_urdf).parent if Path(object_urdf).is_file() else None
    with Simulator(object_urdf) as sim:
        return body_mesh(sim.client, sim.object_id, sim.center, f"object {object_urdf!r}", urdf_dir)
