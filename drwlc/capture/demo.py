"""Captures made the way a person's look, from the simulator: for the capture tests and
benchmarks, and for trying `capture.source: folder` or `photos` without a camera.

* `make_demo_capture`: a folder capture. Not the rig's layout: cameras on a rough hemisphere at
  varying distances, aimed near (not at) the object's centre, with a little roll; a non-square
  OPENCV camera; RGBA frames (the object's mask in the alpha channel) on a textured backdrop;
  nerfstudio's transforms.json.
* `make_person_capture`: photos alone. The object standing on a textured table in a room (a
  static scene, so structure from motion finds features), a hand-held camera walked around it
  (distance, height, roll and aim jittered), no poses and no masks in the folder: nothing the
  simulator knows leaks into it (its truth goes to a separate folder, for scoring only).
"""

from __future__ import annotations

import json
from pathlib import Path

import cv2
import numpy as np

from drwlc.geometry.viewpoint import look_at_c2w


def _rolled(c2w: np.ndarray, deg: float) -> np.ndarray:
    c, s = np.cos(np.radians(deg)), np.sin(np.radians(deg))
    out = c2w.copy()
    out[:3, :2] = c2w[:3, :2] @ np.array([[c, s], [-s, c]])
    return out


def make_demo_capture(folder, object_urdf: str = "racecar/racecar.urdf", count: int = 60, width: int = 160,
                      height: int = 120, fov_deg: float = 55.0, distance=(1.2, 1.6), elevation=(8.0, 75.0),
                      roll_std: float = 2.0, seed: int = 0) -> None:
    """Write `count` RGBA frames and transforms.json into `folder` (module docstring)."""
    from drwlc.sim.simulator import Simulator

    folder = Path(folder)
    rng = np.random.default_rng(seed)
    (folder / "images").mkdir(parents=True, exist_ok=True)
    side = max(width, height)
    f = 0.5 * side / np.tan(np.radians(fov_deg) / 2)
    rows, cols = slice((side - height) // 2, (side - height) // 2 + height), slice((side - width) // 2,
                                                                                   (side - width) // 2 + width)
    frames = []
    with Simulator(object_urdf) as sim:
        for i in range(count):
            theta, phi = np.radians(rng.uniform(0, 360)), np.radians(rng.uniform(*elevation))
            eye = rng.uniform(*distance) * np.array([np.cos(phi) * np.cos(theta), np.cos(phi) * np.sin(theta),
                                                     np.sin(phi)])
            c2w = _rolled(look_at_c2w(eye, rng.normal(0, 0.01, 3)), rng.normal(0, roll_std))
            square = sim.render(c2w, side, float(np.degrees(2 * np.arctan(side / (2 * f)))))
            rgb, mask = square["rgb"][rows, cols], square["mask"][rows, cols]
            yy, xx = np.mgrid[:height, :width]
            backdrop = (((yy // 6 + xx // 6) % 2)[..., None] * rng.uniform(40, 120, 3) + 60
                        + rng.normal(0, 6, (height, width, 3)))
            photo = np.where(mask[..., None], rgb, np.clip(backdrop, 0, 255).astype(np.uint8))
            name = f"images/frame_{i:04d}.png"
            cv2.imwrite(str(folder / name), np.dstack([photo[..., ::-1], mask.astype(np.uint8) * 255]))
            frames.append({"file_path": name, "transform_matrix": c2w.tolist()})
    doc = {"camera_model": "OPENCV", "fl_x": f, "fl_y": f, "cx": width / 2, "cy": height / 2, "w": width,
           "h": height, "k1": 0.0, "k2": 0.0, "p1": 0.0, "p2": 0.0, "frames": frames}
    (folder / "transforms.json").write_text(json.dumps(doc, indent=1))


# ---------------------------------------------------------------------------------------------
# A person's capture: photos alone (issue 41).

TABLE_TOP = (0.75, 0.55)   # the table top's half extents, metres (x, y)
TABLE_HEIGHT = 0.74        # floor to table top, metres
ROOM_HALF = 2.8            # the room's walls stand this far from the table's centre, metres


def _texture_id(client: int, rgb: np.ndarray, folder: Path, name: str) -> int:
    import pybullet

    path = folder / f"{name}.png"
    cv2.imwrite(str(path), rgb[..., ::-1])
    return pybullet.loadTexture(str(path), physicsClientId=client)


def _quad(client: int, corners, texture: int, repeat: float = 1.0) -> int:
    """A textured rectangle (corners (4, 3) counter-clockwise seen from its front, pybullet's
    world); a GEOM_BOX would not do: TinyRenderer draws one texel of a box's texture."""
    import pybullet

    corners = np.asarray(corners, dtype=np.float64)
    normal = np.cross(corners[1] - corners[0], corners[3] - corners[0])
    normal /= np.linalg.norm(normal)
    shape = pybullet.createVisualShape(pybullet.GEOM_MESH, vertices=corners.tolist(), indices=[0, 1, 2, 0, 2, 3],
                                       uvs=[[0, 0], [repeat, 0], [repeat, repeat], [0, repeat]],
                                       normals=[normal.tolist()] * 4, physicsClientId=client)
    body = pybullet.createMultiBody(baseMass=0, baseVisualShapeIndex=shape, physicsClientId=client)
    pybullet.changeVisualShape(body, -1, textureUniqueId=texture, rgbaColor=[1, 1, 1, 1], physicsClientId=client)
    return body


def _leg(client: int, position, half_height: float) -> None:
    import pybullet

    shape = pybullet.createVisualShape(pybullet.GEOM_BOX, halfExtents=[0.03, 0.03, half_height],
                                       rgbaColor=[0.35, 0.25, 0.2, 1], physicsClientId=client)
    pybullet.createMultiBody(baseMass=0, baseVisualShapeIndex=shape, basePosition=list(position),
                             physicsClientId=client)


def rich_texture(size: int, rng: np.random.Generator) -> np.ndarray:
    """A procedural texture with detail at every scale, as wood, cloth or a printed cover has:
    random polygons shaded by fine value noise (`drwlc.composite.textures`)."""
    from drwlc.composite.textures import polygons, value_noise

    fine = np.zeros((size, size), np.float32)
    for cells in (96, 32):
        grid = rng.random((cells, cells)).astype(np.float32)
        fine += cv2.resize(grid, (size, size), interpolation=cv2.INTER_CUBIC)
    shade = 0.55 + 0.45 * fine / 2.0 + 0.3 * (value_noise(size, size, rng) - 0.5)
    return np.clip(np.round(polygons(size, size, rng) * shade[..., None]), 0, 255).astype(np.uint8)


def wood_texture(size: int, rng: np.random.Generator) -> np.ndarray:
    """A table top's texture: warped grain lines in one random hue with fine noise and a few
    darker knots, enough detail for feature matching (procedural, no photograph)."""
    from drwlc.composite.textures import value_noise

    yy, xx = np.mgrid[:size, :size].astype(np.float32)
    warp = 60.0 * value_noise(size, size, rng) + 12.0 * value_noise(size, size, rng)
    grain = 0.5 + 0.5 * np.sin(2 * np.pi * (yy + warp) / rng.uniform(12.0, 24.0))
    fine = cv2.resize(rng.random((64, 64)).astype(np.float32), (size, size), interpolation=cv2.INTER_CUBIC)
    t = np.clip(0.45 * grain + 0.35 * fine + 0.2 * value_noise(size, size, rng), 0, 1)
    for _ in range(int(rng.integers(4, 9))):
        cx, cy, r = rng.uniform(0, size), rng.uniform(0, size), rng.uniform(4, 16)
        t *= 1.0 - 0.6 * np.exp(-((xx - cx) ** 2 + (yy - cy) ** 2) / (2 * r * r))
    hue = rng.uniform(8, 28)  # OpenCV's hue: browns to ochres
    hsv = np.stack([np.full_like(t, hue), np.full_like(t, rng.uniform(90, 190)), 50 + 180 * t], -1)
    return cv2.cvtColor(np.clip(hsv, 0, 255).astype(np.uint8), cv2.COLOR_HSV2RGB)


def build_table_room(sim, rng: np.random.Generator, texture_size: int = 512) -> None:
    """A static room around `sim`'s object: a table under it (its top at the object's floor,
    z = 0 in pybullet's world), its legs, a floor and four walls, each with a procedural texture
    (`rich_texture`: no photograph, so no evaluation-only source) that SfM finds features in."""
    import tempfile

    client = sim.client
    with tempfile.TemporaryDirectory(prefix="drwlc-person-") as tmp:
        tex = [_texture_id(client, wood_texture(texture_size, rng), Path(tmp), "table")]
        tex += [_texture_id(client, rich_texture(texture_size, rng), Path(tmp), f"t{i}") for i in range(6)]
    hx, hy, h, r, top = *TABLE_TOP, TABLE_HEIGHT, ROOM_HALF, 2.6
    _quad(client, [[-hx, -hy, 0], [hx, -hy, 0], [hx, hy, 0], [-hx, hy, 0]], tex[0])
    edge = 0.03  # the table top's thickness
    for a, b in (([-hx, -hy], [hx, -hy]), ([hx, -hy], [hx, hy]), ([hx, hy], [-hx, hy]), ([-hx, hy], [-hx, -hy])):
        _quad(client, [[*a, -edge], [*b, -edge], [*b, 0], [*a, 0]], tex[1], repeat=0.1)
    for sx in (-1, 1):
        for sy in (-1, 1):
            _leg(client, [sx * (hx - 0.06), sy * (hy - 0.06), -(h + edge) / 2], (h - edge) / 2)
    _quad(client, [[-r, -r, -h], [r, -r, -h], [r, r, -h], [-r, r, -h]], tex[2])
    corners = [[r, -r], [r, r], [-r, r], [-r, -r]]
    for side in range(4):
        (ax, ay), (bx, by) = corners[side], corners[side - 1]  # counter-clockwise seen from inside
        _quad(client, [[ax, ay, -h], [bx, by, -h], [bx, by, top - h], [ax, ay, top - h]], tex[3 + side])


PERSON_LOOPS = ((22.0, 0.4), (45.0, 0.4), (68.0, 0.2))  # (elevation in degrees, share of the photos)


def person_cameras(rng: np.random.Generator, count: int, distance=(1.05, 1.6),
                   loops=PERSON_LOOPS, elevation_jitter: float = 5.0,
                   aim_std: float = 0.04, roll_std: float = 6.0) -> np.ndarray:
    """(count, 4, 4) rig-frame c2w of a person walking around the table: loops at the given
    (elevation, share of the frames), azimuth advancing with a random stride, distance, height
    (elevation), aim (the look-at point, metres) and roll (degrees) jittered hand-held."""
    counts = [int(round(share * count)) for _, share in loops]
    counts[0] += count - sum(counts)
    c2ws = []
    for (elevation, _), n in zip(loops, counts):
        start = rng.uniform(0, 360)
        steps = rng.uniform(0.6, 1.4, n)
        azimuths = start + 360.0 * np.cumsum(steps) / steps.sum()
        for theta in np.radians(azimuths):
            phi = np.radians(np.clip(elevation + rng.normal(0, elevation_jitter), 5.0, 85.0))
            eye = rng.uniform(*distance) * np.array([np.cos(phi) * np.cos(theta), np.cos(phi) * np.sin(theta),
                                                     np.sin(phi)])
            c2ws.append(_rolled(look_at_c2w(eye, rng.normal(0, aim_std, 3)),
                                float(np.clip(rng.normal(0, roll_std), -3 * roll_std, 3 * roll_std))))
    return np.stack(c2ws)


def make_person_capture(folder, truth=None, object_urdf: str = "racecar/racecar.urdf", count: int = 60,
                        width: int = 320, height: int = 240, fov_deg: float = 60.0, seed: int = 0,
                        noise_std: float = 0.01, supersample: int = 2, loops=PERSON_LOOPS) -> None:
    """Photos alone, as a person takes them: `count` RGB frames ``images/IMG_0000.png``... of the
    object standing on a textured table in a room, hand-held around it (`person_cameras` on
    `loops`), one camera (`width` x `height`, `fov_deg` horizontal, principal point centred), rendered at
    `supersample` times the size and area-averaged down (a lens and a sensor's pixels integrate
    over their area; TinyRenderer samples one point a pixel and would alias the textures) with
    sensor noise; no poses, no masks. `truth`, when given (a folder outside `folder`), gets what the
    renderer knows and the pipeline must never read: ``truth.json`` (rig-frame c2w of each image,
    the intrinsics) and ``masks/`` (the object's exact masks), for the benchmark's scores."""
    from drwlc.sim.simulator import Simulator

    folder = Path(folder)
    rng = np.random.default_rng(seed)
    (folder / "images").mkdir(parents=True, exist_ok=True)
    side, k = max(width, height), int(supersample)
    f = 0.5 * width / np.tan(np.radians(fov_deg) / 2)
    square_fov = float(np.degrees(2 * np.arctan(side / (2 * f))))
    rows = slice(k * ((side - height) // 2), k * ((side - height) // 2 + height))
    cols = slice(k * ((side - width) // 2), k * ((side - width) // 2 + width))
    c2ws = person_cameras(rng, count, loops=loops)
    records = []
    with Simulator(object_urdf) as sim:
        build_table_room(sim, rng)
        for i, c2w in enumerate(c2ws):
            out = sim.render(c2w, k * side, square_fov)
            rgb = cv2.resize(out["rgb"][rows, cols].astype(np.float32), (width, height), interpolation=cv2.INTER_AREA)
            mask = cv2.resize(out["mask"][rows, cols].astype(np.float32), (width, height),
                              interpolation=cv2.INTER_AREA) >= 0.5
            noisy = rgb + rng.normal(0, 255 * noise_std, rgb.shape)
            name = f"IMG_{i:04d}.png"
            cv2.imwrite(str(folder / "images" / name), np.clip(np.round(noisy), 0, 255).astype(np.uint8)[..., ::-1])
            records.append((name, c2w, mask))
    if truth is not None:
        truth = Path(truth)
        (truth / "masks").mkdir(parents=True, exist_ok=True)
        for name, _, mask in records:
            cv2.imwrite(str(truth / "masks" / name), mask.astype(np.uint8) * 255)
        doc = {"fl_x": f, "fl_y": f, "cx": width / 2, "cy": height / 2, "w": width, "h": height,
               "object": object_urdf, "frames": [{"file_path": f"images/{n}", "transform_matrix": c.tolist()}
                                                 for n, c, _ in records]}
        (truth / "truth.json").write_text(json.dumps(doc, indent=1))
