"""The capture rig: the simulated Kinect rig around the demo object, or a user's capture.

`simulate_capture` renders the rig's 52 views of the true object against the white
backdrop and makes them look like a real capture (per-camera exposure and white
balance, sensor noise, slight blur, light from a fixed direction). It writes

* ``<rig>/images/NNN.png`` and ``<rig>/transforms.json``: what training may read;
* ``<gt>/masks/NNN.png`` and ``<gt>/boxes.json`` (COCO): exact ground truth for tests
  and evaluation only; a separate folder so no training stage can depend on it.

The rig radius is resolved once, here (``capture.radius``: a number, or ``auto`` to size the
rig to the object's bounding sphere, `CaptureConfig.rig_radius`), and recorded in
``<rig>/transforms.json`` as ``rig_radius``: watch, check, learn's pose code, the test sets and
the backgrounds read it there (`drwlc.poses.rig_geometry`) instead of re-deriving it.
The light the simulated rig was captured under is recorded there too (``lighting``), so a
render of the fitted NeRF can be relit (`drwlc.nerf.relight`); an imported capture has none.

`import_capture` validates a user's folder (nerfstudio / instant-ngp transforms.json, images of
any size and camera, masks in the alpha channel or ``masks/``) and writes it into the same
``<rig>`` layout: the masked object on the white backdrop, in the rig's render camera.
"""

from __future__ import annotations

import math
import tempfile
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np
from tqdm import tqdm

from drwlc.boxes import mask_to_box
from drwlc.coco import CocoBuilder
from drwlc.config import knob
from drwlc.effects import CameraEffects
from drwlc.errors import InputError
from drwlc.io import atomic_dir, read_rgb, read_rgba, save_figure, write_png
from drwlc.poses import (Frame, Intrinsics, Transforms, check_symmetry, common_centre, read_capture_transforms,
                         read_transforms, rig_geometry, rig_viewpoints, viewpoint_to_c2w, write_transforms)

# Distinct purposes get distinct random streams from one seed, so the held-out
# and test sets can never share draws with anything used for training.
# The demo object (DESIGN.md): pybullet_data's racecar, loaded at the origin.
DEFAULT_OBJECT = "racecar/racecar.urdf"

(STREAM_CAPTURE, STREAM_HELDOUT, STREAM_BACKGROUNDS, STREAM_TEST_CLEAN, STREAM_TEST_SCENES,
 STREAM_TEST_SHADOWS, STREAM_TEST_PHOTOS, STREAM_TEST_ROOMS_HELDOUT, STREAM_TEST_CAPTURE) = range(9)


def rng_for(seed: int, stream: int) -> np.random.Generator:
    return np.random.default_rng(np.random.SeedSequence([int(seed), int(stream)]))


AUTO = "auto"  # capture.radius: sized to the object (`rig_radius`)


@dataclass(frozen=True)
class CaptureConfig:
    """The `capture` section of params.yaml (defaults: params.yaml's)."""

    # simulate: render the demo object with pybullet's CPU renderer; folder: import a real capture
    source: str = knob("simulate", choices=("simulate", "folder"))
    folder: str = knob("data/capture_in")
    object: str = knob(DEFAULT_OBJECT)       # a URDF inside pybullet_data, or a path
    size: int = knob(128, 16, 2048)          # image width = height in pixels
    fov_deg: float = knob(40.0, 5.0, 120.0)  # horizontal field of view
    # rig radius (camera distance, scene units) in [0.1, 100], or auto: sized to the object (`rig_radius`)
    radius: Any = knob(1.3)
    fill: float = knob(0.6, 0.05, 1.0)       # radius auto: bounding sphere radius / the image's half-width there
    # null, n (n-fold symmetry about the object's up axis, z) or continuous: evaluate also scores theta modulo it
    symmetry: Any = knob(None)
    top_elevation: float = knob(90.0, 60.0, 90.0)  # elevation of the 4-camera top ring
    light_direction: list = knob([0.6, 0.4, 1.0], length=3, items=(-1e6, 1e6))  # world direction toward the light
    heldout_views: int = knob(24, 1, 10000)  # exact renders at poses off the rig, for NeRF quality
    # source folder: share of the capture's frames kept out of nerf_fit, watch and learn (spread over
    # the viewing sphere): real frames with known poses and masks, the `capture_heldout` test sets
    heldout_share: float = knob(0.15, 0.0, 0.5)
    seed: int = knob(0, 0, 2**31 - 1)
    effects: CameraEffects = knob(CameraEffects())  # per-camera imperfections of a real capture

    def validate(self, where) -> None:
        if not np.linalg.norm(self.light_direction) > 0:
            raise where.error(".light_direction must be a non-zero 3-vector")
        r = self.radius
        if r != AUTO and (isinstance(r, bool) or not isinstance(r, (int, float)) or not 0.1 <= r <= 100.0):
            raise where.error(f".radius={r!r} must be a number in [0.1, 100] (scene units) or {AUTO}")
        check_symmetry(self.symmetry, f"{where}.symmetry")

    def lighting(self):
        from drwlc.sim import Lighting  # lazy: pybullet only where the simulator runs

        return Lighting(direction=tuple(float(v) for v in self.light_direction))

    def rig_radius(self, bounding_radius: float) -> float:
        """The rig radius for an object whose bounding sphere has `bounding_radius`: the number
        given, or with ``radius: auto`` the distance at which that sphere's radius is `fill` of
        the image's half-width (so any object fills a similar share of the image and never
        leaves it; the demo racecar gets 1.31 at the default fill and field of view)."""
        if self.radius != AUTO:
            return float(self.radius)
        return float(bounding_radius / (self.fill * math.tan(math.radians(self.fov_deg) / 2.0)))


def simulate_capture(cfg: CaptureConfig, rig_dir: Path, gt_dir: Path) -> Transforms:
    """Render the rig's 52 views with camera effects; write images, poses and ground truth.

    The rig radius is resolved here, once (`CaptureConfig.rig_radius`), and recorded in
    transforms.json (``rig_radius``, with the object's ``object_radius``) for every later stage."""
    from drwlc.sim import Simulator

    rng = rng_for(cfg.seed, STREAM_CAPTURE)
    frames, gt = [], CocoBuilder(info={"description": "exact ground truth of the rig capture"})
    with atomic_dir(rig_dir) as rig_tmp, atomic_dir(gt_dir) as gt_tmp, Simulator(cfg.object, cfg.lighting()) as sim:
        radius = cfg.rig_radius(sim.bounding_radius)
        for i, (theta, phi, gamma) in enumerate(tqdm(rig_viewpoints(radius, cfg.top_elevation), desc="capture",
                                                     unit="view")):
            c2w = viewpoint_to_c2w(theta, phi, gamma)
            out = sim.render(c2w, cfg.size, cfg.fov_deg)
            name = f"images/{i:03d}.png"
            write_png(rig_tmp / name, cfg.effects.apply(out["rgb"], rng))
            write_png(gt_tmp / f"masks/{i:03d}.png", out["mask"].astype(np.uint8) * 255)
            frames.append(Frame(file_path=name, c2w=c2w))
            image_id = gt.add_image(name, cfg.size, cfg.size, mask_file=f"masks/{i:03d}.png")
            box = mask_to_box(out["mask"])
            if box is not None:
                gt.add_annotation(image_id, box, theta, phi, gamma)
        transforms = Transforms(camera_angle_x=math.radians(cfg.fov_deg), frames=frames)
        write_transforms(rig_tmp / "transforms.json", transforms,
                         extra={"rig_radius": radius, "object_radius": sim.bounding_radius, "source": "simulate",
                                # the light baked into the images, for relighting (`drwlc.nerf.relight.rig_light`)
                                "lighting": asdict(cfg.lighting())})
        gt.write(gt_tmp / "boxes.json")
    return transforms


def heldout_viewpoints(cfg: CaptureConfig, radius: float) -> np.ndarray:
    """Random poses off the rig's loops at the rig `radius` (for NeRF quality), from their own random stream."""
    rng = rng_for(cfg.seed, STREAM_HELDOUT)
    theta = rng.uniform(0.0, 360.0, cfg.heldout_views)
    # Elevations between and around the loops, never exactly on a rig loop.
    phi = rng.uniform(5.0, 85.0, cfg.heldout_views)
    on_loop = np.isin(np.round(phi, 3), (0.0, 30.0, 60.0, 90.0))
    phi[on_loop] += 1.0
    return np.stack([theta, phi, np.full_like(theta, radius)], 1)


def render_heldout(cfg: CaptureConfig, out_dir: Path, radius: float) -> None:
    """Exact renders (no camera effects) and masks at held-out poses, as transforms.json."""
    from drwlc.sim import Simulator

    frames = []
    with atomic_dir(out_dir) as tmp, Simulator(cfg.object, cfg.lighting()) as sim:
        for i, (theta, phi, gamma) in enumerate(tqdm(heldout_viewpoints(cfg, radius), desc="heldout", unit="view")):
            c2w = viewpoint_to_c2w(theta, phi, gamma)
            out = sim.render(c2w, cfg.size, cfg.fov_deg)
            write_png(tmp / f"images/{i:03d}.png", out["rgb"])
            write_png(tmp / f"masks/{i:03d}.png", out["mask"].astype(np.uint8) * 255)
            frames.append(Frame(file_path=f"images/{i:03d}.png", c2w=c2w))
        write_transforms(tmp / "transforms.json", Transforms(math.radians(cfg.fov_deg), frames),
                         extra={"ground_truth": True, "masks": "masks"})


MASK_SUFFIXES = (".png", ".jpg", ".jpeg", ".bmp", ".webp", ".tif", ".tiff")


def frame_mask_path(folder: Path, frame_doc: dict, file_path: str) -> Path | None:
    """Where a frame's object mask is: its ``mask_path`` (nerfstudio), else a file of the
    image's name (any image suffix) in ``<folder>/masks/``, else None (the alpha channel, if any)."""
    if frame_doc.get("mask_path"):
        return folder / str(frame_doc["mask_path"])
    stem = Path(file_path).stem
    for suffix in MASK_SUFFIXES:
        candidate = folder / "masks" / f"{stem}{suffix}"
        if candidate.is_file():
            return candidate
    return None


def frame_alpha(folder: Path, frame_doc: dict, file_path: str, rgba_alpha) -> tuple[np.ndarray | None, str]:
    """A frame's object mask as float32 (H, W) in [0, 1] and where it came from ("masks",
    "alpha" or "none"): a mask file wins over the image's alpha channel."""
    from drwlc.io import read_gray

    path = frame_mask_path(folder, frame_doc, file_path)
    if path is not None:
        return read_gray(path, "mask").astype(np.float32) / 255.0, "masks"
    if rgba_alpha is not None:
        return rgba_alpha.astype(np.float32) / 255.0, "alpha"
    return None, "none"


def on_white(rgb: np.ndarray, alpha: np.ndarray | None, source, target, where: str) -> np.ndarray:
    """A frame (uint8 RGB, object mask `alpha` or None) seen by the rig's `target` camera, the
    object on the white backdrop (`resampled_frame`)."""
    return resampled_frame(rgb, alpha, source, target, where)[0]


def resampled_frame(rgb: np.ndarray, alpha: np.ndarray | None, source, target, where: str):
    """A frame as the rig's `target` camera sees it: (on white uint8, alpha float32 (H, W) or
    None, as photographed uint8). On white: premultiplied, so no backdrop colour bleeds into the
    edge; where the target sees past the image the backdrop is white, true only when the object
    lies wholly inside the image, so a mask touching the border there is refused."""
    from drwlc.camera import reaches_outside, remap_to_camera

    photographed = to_uint8(remap_to_camera(rgb.astype(np.float32), source, target, border=255.0))
    if alpha is None:  # no mask: the capture's backdrop is white already
        return photographed, None, photographed
    if reaches_outside(source, target) and _touches_border(alpha):
        raise InputError(f"{where}: the object touches the image border and the rig's view reaches past it; "
                         f"lower capture.fov_deg to at most {source.widest_square_fov():.1f}")
    a = remap_to_camera(alpha, source, target, border=0.0)
    premultiplied = remap_to_camera(rgb.astype(np.float32) * alpha[..., None], source, target, border=0.0)
    return to_uint8(premultiplied + 255.0 * (1.0 - a[..., None])), a, photographed


MIN_FRAMES_TO_HOLD_OUT = 20  # fewer frames than this and none can be spared for evaluation
WHITE_DISTANCE = 0.08        # a mask-less capture: colour distance from white that counts as the object


def heldout_frames(c2ws: np.ndarray, share: float) -> list[int]:
    """Indices of `share` of the frames, spread over the viewing sphere: farthest-point sampling
    of the cameras' directions from the centre, from the frame nearest the mean direction (so the
    choice depends on the poses alone, not on the frames' order beyond ties)."""
    n = int(round(share * len(c2ws)))
    if n == 0:
        return []
    dirs = c2ws[:, :3, 3] / np.linalg.norm(c2ws[:, :3, 3], axis=1, keepdims=True).clip(min=1e-12)
    mean = dirs.mean(0)
    chosen = [int(np.argmax(dirs @ (mean / max(np.linalg.norm(mean), 1e-12))))]
    nearest = 1.0 - dirs @ dirs[chosen[0]]
    while len(chosen) < n:
        nxt = int(np.argmax(nearest))
        chosen.append(nxt)
        nearest = np.minimum(nearest, 1.0 - dirs @ dirs[nxt])
    return sorted(chosen)


def _touches_border(alpha: np.ndarray, level: float = 0.5) -> bool:
    return bool((alpha[0] > level).any() or (alpha[-1] > level).any() or (alpha[:, 0] > level).any()
                or (alpha[:, -1] > level).any())


def to_uint8(image: np.ndarray) -> np.ndarray:
    return np.clip(np.round(image), 0, 255).astype(np.uint8)


def import_capture(folder: Path, rig_dir: Path, size: int = 128, fov_deg: float = 40.0,
                   heldout_dir: Path | None = None, heldout_share: float = 0.0) -> Transforms:
    """A user's capture (nerfstudio / instant-ngp transforms.json and images of any size and
    camera, see `drwlc.camera.frame_camera`; the object's mask in each image's alpha channel or
    in ``masks/``, any backdrop) in the rig layout: every frame resampled into the rig's square
    `size` camera of `fov_deg`, the masked object on the white backdrop, and the poses moved so
    that the point every camera looks at is the origin (the rig centre). Without masks the
    images' backdrop must be white already. `heldout_share` of the frames (`heldout_frames`) go
    to `heldout_dir` instead of the rig, with their masks and the frames as photographed
    (``photos/``): the ground truth of nerf_fit's held-out report and of the `capture_heldout`
    test sets. Nothing is written unless every frame imports."""
    from drwlc.camera import frame_camera

    folder = Path(folder)
    if not folder.is_dir():
        raise InputError(f"{folder}: capture folder not found (capture.folder)")
    tf_path = folder / "transforms.json"
    doc, frames_in = read_capture_transforms(tf_path)
    if heldout_share > 0 and len(frames_in) < MIN_FRAMES_TO_HOLD_OUT:
        raise InputError(f"{tf_path}: {len(frames_in)} frames, too few to hold any out for evaluation (at least "
                         f"{MIN_FRAMES_TO_HOLD_OUT}); add frames or set capture.heldout_share: 0")
    target = Intrinsics.from_fov(size, fov_deg)
    centre, _ = common_centre(np.stack([f.c2w for f in frames_in]))
    held = set(heldout_frames(np.stack([f.c2w for f in frames_in]) - _translation(centre), heldout_share)
               if heldout_dir is not None else [])
    frames, held_frames, sources = [], [], set()
    held_out = atomic_dir(heldout_dir) if heldout_dir is not None else tempfile.TemporaryDirectory()
    with atomic_dir(rig_dir) as tmp, held_out as held_tmp:
        held_tmp = Path(held_tmp)
        for i, (frame, frame_doc) in enumerate(zip(tqdm(frames_in, desc="import capture", unit="image"), doc["frames"])):
            where = f"{tf_path}: frames[{i}] ({frame.file_path})"
            rgb, rgba_alpha = read_rgba(folder / frame.file_path)
            alpha, source = frame_alpha(folder, frame_doc, frame.file_path, rgba_alpha)
            if alpha is not None and alpha.shape != rgb.shape[:2]:
                raise InputError(f"{frame_mask_path(folder, frame_doc, frame.file_path) or folder / frame.file_path}: "
                                 f"mask is {alpha.shape[1]}x{alpha.shape[0]}, its image {frame.file_path} is "
                                 f"{rgb.shape[1]}x{rgb.shape[0]}")
            sources.add(source)
            if len(sources) > 1:
                raise InputError(f"{where}: mask from {source}, the frames before from {sorted(sources - {source})[0]}; "
                                 f"give every frame a mask the same way (alpha channel or masks/) or none")
            camera = frame_camera(doc, frame_doc, rgb.shape[1], rgb.shape[0], where)
            white, a, photographed = resampled_frame(rgb, alpha, camera, target, where)
            c2w = np.array(frame.c2w, dtype=np.float64)
            c2w[:3, 3] -= centre
            if i in held:
                name = f"images/{len(held_frames):03d}.png"
                if a is None:  # the backdrop is white: the object is what is not
                    a = (np.abs(white.astype(np.float32) / 255.0 - 1.0).max(-1) > WHITE_DISTANCE).astype(np.float32)
                write_png(held_tmp / name, white)
                write_png(held_tmp / name.replace("images/", "masks/"), to_uint8(255.0 * (a >= 0.5)))
                write_png(held_tmp / name.replace("images/", "photos/"), photographed)
                write_png(held_tmp / name.replace("images/", "alpha/"), to_uint8(255.0 * a))
                held_frames.append(Frame(file_path=name, c2w=c2w))
                continue
            name = f"images/{len(frames):03d}.png"
            write_png(tmp / name, white)
            frames.append(Frame(file_path=name, c2w=c2w))
        radius = float(np.median([f.viewpoint[2] for f in frames]))
        out = Transforms(math.radians(fov_deg), frames)
        write_transforms(tmp / "transforms.json", out,
                         extra={"rig_radius": radius, "source": str(folder), "masks": sorted(sources)[0],
                                "centre_offset": [float(v) for v in centre], "heldout_frames": sorted(held)})
        if heldout_dir is not None and held_frames:
            write_transforms(held_tmp / "transforms.json", Transforms(math.radians(fov_deg), held_frames),
                             extra={"ground_truth": True, "masks": "masks", "source": "capture",
                                    "capture_frames": sorted(held)})
        elif heldout_dir is not None:
            (held_tmp / "NO_GROUND_TRUTH").write_text(f"real capture from {folder}: no frames held out "
                                                      "(capture.heldout_share: 0)\n")
    return out


def _translation(offset: np.ndarray) -> np.ndarray:
    """A (4, 4) that subtracted from a c2w moves its camera by -offset and nothing else."""
    t = np.zeros((4, 4))
    t[:3, 3] = offset
    return t


def write_no_ground_truth(out_dir: Path, reason: str) -> None:
    """For a real capture: an explicit marker that no exact ground truth exists."""
    with atomic_dir(out_dir) as tmp:
        (tmp / "NO_GROUND_TRUTH").write_text(reason + "\n")


def contact_sheet(rig_dir: Path, path: Path, columns: int = 8) -> None:
    """A grid of every rig view, labelled with its (theta, phi), as one PNG."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    transforms = read_transforms(rig_dir / "transforms.json")
    n = len(transforms.frames)
    rows = -(-n // columns)
    fig, axes = plt.subplots(rows, columns, figsize=(columns * 1.3, rows * 1.4))
    for ax in axes.flat:
        ax.axis("off")
    for ax, frame in zip(axes.flat, transforms.frames):
        theta, phi, _ = frame.viewpoint
        ax.imshow(read_rgb(rig_dir / frame.file_path))
        ax.set_title(f"θ={theta:.1f} φ={phi:.0f}", fontsize=6)
    fig.suptitle(f"rig capture: {n} views", fontsize=9)
    fig.tight_layout()
    save_figure(fig, path)


def run_capture(cfg: CaptureConfig, rig, rig_gt, heldout, sheet) -> None:
    """The capture stage: simulate (default) or import a real capture, then the contact sheet."""
    rig_dir, gt_dir, heldout_dir, sheet = Path(rig), Path(rig_gt), Path(heldout), Path(sheet)
    if cfg.source == "simulate":
        simulate_capture(cfg, rig_dir, gt_dir)
        render_heldout(cfg, heldout_dir, rig_geometry(rig_dir / "transforms.json")[0])
    else:
        import_capture(Path(cfg.folder), rig_dir, cfg.size, cfg.fov_deg, heldout_dir, cfg.heldout_share)
        write_no_ground_truth(gt_dir, f"real capture from {cfg.folder}: no exact ground truth of the rig frames")
    contact_sheet(rig_dir, sheet)

