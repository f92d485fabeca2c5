"""The `photos` test set: the true object composited onto real photographs, exact ground truth.

The object is rendered by the simulator (exact mask) from a random viewpoint, off-centre, under
a light of the evaluation part of the split (`drwlc.sim.lighting.eval_lighting`) or the simulator's
default, and pasted onto a random crop (scale, place, flip) of a photograph shipped in
scikit-image's `skimage.data`. Those photographs are **evaluation only** (DESIGN.md): nothing in
training reads them. In some images a patch cut from another photograph covers part of the
object; the box is the box of the object's visible pixels. The evaluation camera effects
(`drwlc.sim.effects.EvalCameraEffects`) finish the image.
"""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
from tqdm import tqdm

from drwlc.core.io import atomic_dir, write_png
from drwlc.core.seeds import STREAM_TEST_PHOTOS, rng_for
from drwlc.formats.coco import CocoBuilder
from drwlc.geometry.boxes import mask_to_box
from drwlc.geometry.viewpoint import look_at_c2w
from drwlc.sim.assets import package_photo
from drwlc.sim.effects import EvalCameraEffects
from drwlc.sim.lighting import eval_lighting, render_lit
from drwlc.sim.rooms import SceneSetConfig
from drwlc.sim.simulator import Simulator
from drwlc.testsets.framing import (
    object_to_camera,
    pose_fields,
    scene_camera,
    set_intrinsics,
    viewpoint_in_object_frame,
)

# Scene photographs of skimage.data (evaluation only; its texture photos dress `rooms_heldout`).
PHOTOS = ("astronaut.png", "camera.png", "chelsea.png", "coffee.png", "rocket.jpg", "motorcycle_left.png",
          "coins.png", "page.png", "moon.png", "hubble_deep_field.jpg", "clock_motion.png", "retina.jpg")


def random_crop(photo: np.ndarray, size: int, rng: np.random.Generator) -> np.ndarray:
    """A square crop of 25-100% of the photo's short side at a random place, maybe mirrored,
    resized to `size`."""
    h, w = photo.shape[:2]
    side = int(round(min(h, w) * rng.uniform(0.25, 1.0)))
    y, x = int(rng.integers(0, h - side + 1)), int(rng.integers(0, w - side + 1))
    crop = photo[y:y + side, x:x + side]
    if rng.random() < 0.5:
        crop = crop[:, ::-1]
    return cv2.resize(np.ascontiguousarray(crop), (size, size), interpolation=cv2.INTER_AREA)


def occluding_patch(box, size: int, rng: np.random.Generator) -> np.ndarray:
    """A bool (size, size) ellipse or rectangle over part of the box [x, y, w, h]."""
    x, y, w, h = box
    cx, cy = x + rng.uniform(0, w), y + rng.uniform(0, h)
    rx, ry = rng.uniform(0.2, 0.6) * w, rng.uniform(0.2, 0.6) * h
    patch = np.zeros((size, size), np.uint8)
    if rng.random() < 0.5:
        cv2.ellipse(patch, (int(cx), int(cy)), (max(1, int(rx)), max(1, int(ry))), float(rng.uniform(0, 180)),
                    0, 360, 1, -1)
    else:
        cv2.rectangle(patch, (int(cx - rx), int(cy - ry)), (int(cx + rx), int(cy + ry)), 1, -1)
    return patch.astype(bool)


def make_photos_test(cfg: SceneSetConfig, count: int, out_dir: Path, object_urdf: str, min_visible: float = 0.4,
                     min_pixels: int = 30, occluder_share: float = 0.3) -> None:
    """`count` composites of the object on the package photographs (module docstring)."""
    rng = rng_for(cfg.seed, STREAM_TEST_PHOTOS)
    photos = [package_photo(name) for name in PHOTOS]
    effects = EvalCameraEffects()
    coco = CocoBuilder(info={"description": "drwlc photos test set: exact ground truth, the object on "
                                            "scikit-image's photographs (evaluation only)"})
    k = set_intrinsics(cfg).opencv_matrix().tolist()
    centre = np.zeros(3)  # the object at the rig origin: the rig frame is its own
    with atomic_dir(out_dir) as tmp, Simulator(object_urdf) as sim:
        bar = tqdm(total=count, desc="test photos", unit="image")
        i = attempts = 0
        while i < count:
            attempts += 1
            if attempts > 20 * count:
                raise RuntimeError("photos test set: too few usable views; check the set's parameters")
            eye, target = scene_camera(rng, cfg, centre, 0.0, spread=0.5)
            c2w = look_at_c2w(eye, target)
            c2w_world = c2w.copy()
            c2w_world[:3, 3] += sim.center
            lights = eval_lighting(rng) if rng.random() < 0.6 else sim.lighting
            out = render_lit(sim, c2w_world, cfg.size, cfg.fov_deg, lights)
            whole = out["seg"] == sim.object_id
            if whole.sum() < min_pixels:
                continue
            photo = int(rng.integers(len(photos)))
            image = random_crop(photos[photo], cfg.size, rng)
            image = np.where(whole[..., None], out["rgb"], image)
            visible, occluded = whole, False
            if rng.random() < occluder_share:
                patch = occluding_patch(mask_to_box(whole), cfg.size, rng)
                if (whole & ~patch).sum() >= max(min_pixels, min_visible * whole.sum()):
                    other = random_crop(photos[(photo + 1 + int(rng.integers(len(photos) - 1))) % len(photos)],
                                        cfg.size, rng)
                    image = np.where(patch[..., None], other, image)
                    visible, occluded = whole & ~patch, True
            theta, phi, gamma = viewpoint_in_object_frame(c2w, centre, 0.0)
            name, mask_name = f"images/{i:05d}.png", f"masks/{i:05d}.png"
            write_png(tmp / name, effects.apply(np.ascontiguousarray(image), rng))
            write_png(tmp / mask_name, visible.astype(np.uint8) * 255)
            image_id = coco.add_image(name, cfg.size, cfg.size, mask_file=mask_name, K=k)
            coco.add_annotation(image_id, mask_to_box(visible), theta, phi, gamma,
                                visible_fraction=float(visible.sum() / whole.sum()), occluded_by_photo=occluded,
                                photo=PHOTOS[photo], **pose_fields(*object_to_camera(c2w, centre, 0.0)))
            i += 1
            bar.update(1)
        bar.close()
        coco.write(tmp / "annotations.json")
