"""The `photos_scales` test set: the true object at any distance and place in photographs of a
person's camera sizes, exact ground truth.

Each image is 640 x 480 or 320 x 240 (alternately), seen by a camera of a phone's field of view
(`fov_range`, horizontal, a new one each image) from 0.7 to 5 times the rig's distance
(`gamma_range`, log-uniform, so every size is as common), the object anywhere in the frame and
partly outside it: 16 to 200 px wide. The object is rendered by the simulator under a light of
the evaluation part of the split (`drwlc.sim.lighting.eval_lighting`) or the simulator's default,
pasted onto a crop of a photograph shipped in scikit-image's `skimage.data` (evaluation only,
DESIGN.md: nothing in training reads them), in some images partly covered by a patch of another
photograph, and the evaluation camera effects finish it. The box is the box of the object's
visible pixels; each image carries its own intrinsics ``K``, each annotation the exact R, t.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np
from tqdm import tqdm

from drwlc.core.io import atomic_dir, write_png
from drwlc.core.seeds import STREAM_TEST_PHOTOS_SCALES, rng_for
from drwlc.formats.coco import CocoBuilder
from drwlc.geometry.boxes import mask_to_box
from drwlc.geometry.intrinsics import Intrinsics
from drwlc.geometry.viewpoint import camera_position, look_at_c2w
from drwlc.sim.assets import package_photo
from drwlc.sim.effects import EvalCameraEffects
from drwlc.sim.lighting import eval_lighting, render_lit
from drwlc.sim.simulator import Simulator
from drwlc.testsets.framing import object_to_camera, pose_fields, viewpoint_in_object_frame
from drwlc.testsets.photos import PHOTOS, occluding_patch

SIZES = ((640, 480), (320, 240))


@dataclass(frozen=True)
class ScalesConfig:
    """How the set is drawn: the rig radius its distances are relative to, and its ranges."""

    radius: float = 1.3                   # the rig radius (transforms.json's rig_radius)
    gamma_range: tuple = (0.7, 5.0)       # camera distance, share of the rig radius (log-uniform)
    fov_range: tuple = (50.0, 75.0)       # horizontal field of view, degrees
    min_box_px: int = 12                  # least visible box side kept, px
    seed: int = 1000


def photo_crop(photo: np.ndarray, width: int, height: int, rng: np.random.Generator) -> np.ndarray:
    """A crop of `photo` of the image's aspect, 40-100% of the largest such crop, maybe mirrored,
    resized to width x height."""
    h, w = photo.shape[:2]
    aspect = width / height
    cw = min(w, h * aspect) * rng.uniform(0.4, 1.0)
    ch = cw / aspect
    x, y = int(rng.integers(0, max(1, int(w - cw) + 1))), int(rng.integers(0, max(1, int(h - ch) + 1)))
    crop = photo[y:y + max(1, int(ch)), x:x + max(1, int(cw))]
    if rng.random() < 0.5:
        crop = crop[:, ::-1]
    return cv2.resize(np.ascontiguousarray(crop), (width, height), interpolation=cv2.INTER_AREA)


def camera(rng: np.random.Generator, cfg: ScalesConfig, width: int, height: int, fov_deg: float):
    """A camera-to-object (4, 4) seeing the object (at the origin) from a random viewpoint and
    distance, with the object's centre at a random pixel (up to its edge outside the frame)."""
    theta, phi = float(rng.uniform(0.0, 360.0)), float(rng.uniform(0.0, 90.0))
    lo, hi = cfg.gamma_range
    gamma = float(math.exp(rng.uniform(math.log(lo), math.log(hi)))) * cfg.radius
    eye = camera_position(theta, phi, gamma)
    centred = look_at_c2w(eye, np.zeros(3))
    # Move the look-at point across the image plane: the object's centre lands at (u, v) away
    # from the image centre, in the image's half-width / half-height units.
    half_w = gamma * math.tan(math.radians(fov_deg) / 2)
    u, v = rng.uniform(-1.0, 1.0), rng.uniform(-1.0, 1.0)
    target = centred[:3, :2] @ np.array([u * half_w, v * half_w * height / width])
    return look_at_c2w(eye, target)


def make_photos_scales_test(cfg: ScalesConfig, count: int, out_dir: Path, object_urdf: str,
                            min_visible: float = 0.4, occluder_share: float = 0.2) -> None:
    """`count` images of the object at any distance and place on the package photographs
    (module docstring)."""
    rng = rng_for(cfg.seed, STREAM_TEST_PHOTOS_SCALES)
    photos = [package_photo(name) for name in PHOTOS]
    effects = EvalCameraEffects()
    coco = CocoBuilder(info={"description": "drwlc photos_scales test set: exact ground truth, the object at "
                                            "0.7-5x the rig distance anywhere in 640x480 and 320x240 photographs "
                                            "of scikit-image (evaluation only)"})
    with atomic_dir(out_dir) as tmp, Simulator(object_urdf) as sim:
        bar = tqdm(total=count, desc="test photos_scales", unit="image")
        i = attempts = 0
        while i < count:
            attempts += 1
            if attempts > 20 * count:
                raise RuntimeError("photos_scales test set: too few usable views; check the set's parameters")
            width, height = SIZES[i % len(SIZES)]
            fov = float(rng.uniform(*cfg.fov_range))
            c2w = camera(rng, cfg, width, height, fov)
            c2w_world = c2w.copy()
            c2w_world[:3, 3] += sim.center
            lights = eval_lighting(rng) if rng.random() < 0.6 else sim.lighting
            # The simulator renders squares: a width x width view, its middle rows are the image.
            out = render_lit(sim, c2w_world, width, fov, lights)
            top = (width - height) // 2
            rgb, whole = out["rgb"][top:top + height], (out["seg"] == sim.object_id)[top:top + height]
            box = mask_to_box(whole)
            if box is None or max(box[2], box[3]) < cfg.min_box_px:
                continue
            photo = int(rng.integers(len(photos)))
            image = np.where(whole[..., None], rgb, photo_crop(photos[photo], width, height, rng))
            visible, occluded = whole, False
            if rng.random() < occluder_share:
                patch = occluding_patch(box, max(width, height), rng)[:height, :width]
                if (whole & ~patch).sum() >= max(cfg.min_box_px, min_visible * whole.sum()):
                    other = photo_crop(photos[(photo + 1) % len(photos)], width, height, rng)
                    image = np.where(patch[..., None], other, image)
                    visible, occluded = whole & ~patch, True
            intr = Intrinsics.from_fov((width, height), fov)
            theta, phi, gamma = viewpoint_in_object_frame(c2w, np.zeros(3), 0.0)
            name, mask_name = f"images/{i:05d}.png", f"masks/{i:05d}.png"
            write_png(tmp / name, effects.apply(np.ascontiguousarray(image), rng))
            write_png(tmp / mask_name, visible.astype(np.uint8) * 255)
            image_id = coco.add_image(name, width, height, mask_file=mask_name, K=intr.opencv_matrix().tolist(),
                                      fov_deg=fov)
            coco.add_annotation(image_id, mask_to_box(visible), theta, phi, gamma,
                                visible_fraction=float(visible.sum() / whole.sum()), occluded_by_photo=occluded,
                                photo=PHOTOS[photo], **pose_fields(*object_to_camera(c2w, np.zeros(3), 0.0)))
            i += 1
            bar.update(1)
        bar.close()
        coco.write(tmp / "annotations.json")
