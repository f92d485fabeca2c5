"""The capture rig: the simulated Kinect rig around the demo object, or a user's capture.

`simulate_capture` renders the rig's 52 views of the true object against the white
backdrop and makes them look like a real capture (per-camera exposure and white
balance, sensor noise, slight blur, light from a fixed direction). It writes

* ``<rig>/images/NNN.png`` and ``<rig>/transforms.json``: what training may read;
* ``<gt>/masks/NNN.png`` and ``<gt>/boxes.json`` (COCO): exact ground truth for tests
  and evaluation only; a separate folder so no training stage can depend on it.

`import_capture` validates a user's folder (images + transforms.json, any resolution)
and writes it into the same ``<rig>`` layout.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from tqdm import tqdm

from drwlc.boxes import mask_to_box
from drwlc.coco import CocoBuilder
from drwlc.config import knob
from drwlc.effects import CameraEffects
from drwlc.errors import InputError
from drwlc.io import atomic_dir, read_rgb, write_png
from drwlc.poses import Frame, Transforms, read_transforms, rig_viewpoints, viewpoint_to_c2w, write_transforms

# Distinct purposes get distinct random streams from one seed, so the held-out
# and test sets can never share draws with anything used for training.
# The demo object (DESIGN.md): pybullet_data's racecar, loaded at the origin.
DEFAULT_OBJECT = "racecar/racecar.urdf"

(STREAM_CAPTURE, STREAM_HELDOUT, STREAM_BACKGROUNDS, STREAM_TEST_CLEAN, STREAM_TEST_SCENES,
 STREAM_TEST_SHADOWS) = range(6)


def rng_for(seed: int, stream: int) -> np.random.Generator:
    return np.random.default_rng(np.random.SeedSequence([int(seed), int(stream)]))


@dataclass(frozen=True)
class CaptureConfig:
    """The `capture` section of params.yaml (defaults: params.yaml's)."""

    # simulate: render the demo object with pybullet's CPU renderer; folder: import a real capture
    source: str = knob("simulate", choices=("simulate", "folder"))
    folder: str = knob("data/capture_in")
    object: str = knob(DEFAULT_OBJECT)       # a URDF inside pybullet_data, or a path
    size: int = knob(128, 16, 2048)          # image width = height in pixels
    fov_deg: float = knob(40.0, 5.0, 120.0)  # horizontal field of view
    radius: float = knob(1.3, 0.1, 100.0)    # rig radius (camera distance, scene units)
    top_elevation: float = knob(90.0, 60.0, 90.0)  # elevation of the 4-camera top ring
    light_direction: list = knob([0.6, 0.4, 1.0], length=3, items=(-1e6, 1e6))  # world direction toward the light
    heldout_views: int = knob(24, 1, 10000)  # exact renders at poses off the rig, for NeRF quality
    seed: int = knob(0, 0, 2**31 - 1)
    effects: CameraEffects = knob(CameraEffects())  # per-camera imperfections of a real capture

    def validate(self, where) -> None:
        if not np.linalg.norm(self.light_direction) > 0:
            raise where.error(".light_direction must be a non-zero 3-vector")

    def lighting(self):
        from drwlc.sim import Lighting  # lazy: pybullet only where the simulator runs

        return Lighting(direction=tuple(float(v) for v in self.light_direction))


def simulate_capture(cfg: CaptureConfig, rig_dir: Path, gt_dir: Path) -> Transforms:
    """Render the rig's 52 views with camera effects; write images, poses and ground truth."""
    from drwlc.sim import Simulator

    viewpoints = rig_viewpoints(cfg.radius, cfg.top_elevation)
    rng = rng_for(cfg.seed, STREAM_CAPTURE)
    frames, gt = [], CocoBuilder(info={"description": "exact ground truth of the rig capture"})
    with atomic_dir(rig_dir) as rig_tmp, atomic_dir(gt_dir) as gt_tmp, Simulator(cfg.object, cfg.lighting()) as sim:
        for i, (theta, phi, gamma) in enumerate(tqdm(viewpoints, desc="capture", unit="view")):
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
                         extra={"rig_radius": cfg.radius, "source": "simulate"})
        gt.write(gt_tmp / "boxes.json")
    return transforms


def heldout_viewpoints(cfg: CaptureConfig) -> np.ndarray:
    """Random poses off the rig's loops (for NeRF quality), from their own random stream."""
    rng = rng_for(cfg.seed, STREAM_HELDOUT)
    theta = rng.uniform(0.0, 360.0, cfg.heldout_views)
    # Elevations between and around the loops, never exactly on a rig loop.
    phi = rng.uniform(5.0, 85.0, cfg.heldout_views)
    on_loop = np.isin(np.round(phi, 3), (0.0, 30.0, 60.0, 90.0))
    phi[on_loop] += 1.0
    return np.stack([theta, phi, np.full_like(theta, cfg.radius)], 1)


def render_heldout(cfg: CaptureConfig, out_dir: Path) -> None:
    """Exact renders (no camera effects) and masks at held-out poses, as transforms.json."""
    from drwlc.sim import Simulator

    frames = []
    with atomic_dir(out_dir) as tmp, Simulator(cfg.object, cfg.lighting()) as sim:
        for i, (theta, phi, gamma) in enumerate(tqdm(heldout_viewpoints(cfg), desc="heldout", unit="view")):
            c2w = viewpoint_to_c2w(theta, phi, gamma)
            out = sim.render(c2w, cfg.size, cfg.fov_deg)
            write_png(tmp / f"images/{i:03d}.png", out["rgb"])
            write_png(tmp / f"masks/{i:03d}.png", out["mask"].astype(np.uint8) * 255)
            frames.append(Frame(file_path=f"images/{i:03d}.png", c2w=c2w))
        write_transforms(tmp / "transforms.json", Transforms(math.radians(cfg.fov_deg), frames),
                         extra={"ground_truth": True, "masks": "masks"})


def import_capture(folder: Path, rig_dir: Path) -> Transforms:
    """Validate a user's capture (images + transforms.json) and copy it into the rig layout."""
    folder = Path(folder)
    transforms = read_transforms(folder / "transforms.json")
    shapes, frames = set(), []
    with atomic_dir(rig_dir) as tmp:
        for i, frame in enumerate(tqdm(transforms.frames, desc="import capture", unit="image")):
            rgb = read_rgb(folder / frame.file_path)
            shapes.add(rgb.shape)
            if len(shapes) > 1:
                raise InputError(f"{folder / frame.file_path}: image size {rgb.shape[1]}x{rgb.shape[0]} "
                                 f"differs from the capture's other images")
            name = f"images/{i:03d}.png"
            write_png(tmp / name, rgb)
            frames.append(Frame(file_path=name, c2w=frame.c2w))
        radius = float(np.median([f.viewpoint[2] for f in frames]))
        out = Transforms(transforms.camera_angle_x, frames)
        write_transforms(tmp / "transforms.json", out, extra={"rig_radius": radius, "source": str(folder)})
    return out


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
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.tmp.png")
    fig.savefig(tmp, dpi=110)
    plt.close(fig)
    tmp.replace(path)


def run_capture(cfg: CaptureConfig, rig, rig_gt, heldout, sheet) -> None:
    """The capture stage: simulate (default) or import a real capture, then the contact sheet."""
    rig_dir, gt_dir, heldout_dir, sheet = Path(rig), Path(rig_gt), Path(heldout), Path(sheet)
    if cfg.source == "simulate":
        simulate_capture(cfg, rig_dir, gt_dir)
        render_heldout(cfg, heldout_dir)
    else:
        import_capture(Path(cfg.folder), rig_dir)
        reason = f"real capture from {cfg.folder}: no exact ground truth"
        write_no_ground_truth(gt_dir, reason)
        write_no_ground_truth(heldout_dir, reason)
    contact_sheet(rig_dir, sheet)

