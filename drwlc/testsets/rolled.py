"""Rolled variants of a test set: each image turned about its principal point, as a hand-held
camera rolled about its optical axis sees the scene, with the exact pose that goes with it.

A camera rolled by Q (a rotation about its z axis) sees a point x_c at Q x_c: the depth is
unchanged and, for square pixels, the image turns by Q's 2D block about the principal point. So
the rolled image is the original warped by that turn, the object's pose becomes (Q R, Q t) and
its viewpoint (theta, phi, gamma) stays. The corners the turn brings in are the image's mean colour
(a real rolled camera would see more of the scene there); the box is the turned mask's.
"""

from __future__ import annotations

import cv2
import numpy as np

from drwlc.geometry.boxes import mask_to_box

TRIES = 8  # rolls drawn before an image is kept unrolled (its object would leave the frame)


def roll_image(image: np.ndarray, k: np.ndarray, roll_deg: float, interpolation: int = cv2.INTER_LINEAR):
    """(the image turned by `roll_deg` about K's principal point (OpenCV K), Q (3, 3)): a
    positive roll turns the picture counter-clockwise on screen; the corners it brings in are
    the image's mean colour (a mirrored border would show a second, mirrored object)."""
    m = cv2.getRotationMatrix2D((float(k[0][2]), float(k[1][2])), float(roll_deg), 1.0)
    h, w = image.shape[:2]
    fill = tuple(float(c) for c in np.atleast_1d(image.reshape(h * w, -1).mean(0)))
    out = cv2.warpAffine(image, m, (w, h), flags=interpolation, borderMode=cv2.BORDER_CONSTANT, borderValue=fill)
    q = np.eye(3)
    q[:2, :2] = m[:, :2]
    return out, q


def rolled_set(images: list, labels: dict, masks: dict, max_deg: float, seed: int) -> tuple[list, dict, list]:
    """Images, COCO labels and the roll (degrees) of each image: rolled by U[-max_deg, max_deg], drawn
    again (up to `TRIES` times) while the object would keep under half of its visible pixels.
    `masks` {image id: the object's visible mask (H, W) bool}."""
    rng = np.random.default_rng(np.random.SeedSequence([int(seed), 4517]))
    by_image = {}
    for ann in labels["annotations"]:
        by_image.setdefault(int(ann["image_id"]), []).append(ann)
    out_images, anns, rolls = [], [], []
    for image, info in zip(images, labels["images"]):
        k = np.asarray(info["K"], dtype=np.float64)
        if abs(k[0, 0] - k[1, 1]) > 1e-6 * k[0, 0]:
            raise ValueError(f"image {info['id']}: a roll turns the image only for square pixels (fx = fy)")
        mask = masks[int(info["id"])]
        for attempt in range(TRIES + 1):
            roll = float(rng.uniform(-max_deg, max_deg)) if attempt < TRIES else 0.0
            turned, q = roll_image(mask.astype(np.uint8), k, roll, cv2.INTER_NEAREST)
            if turned.sum() >= 0.5 * max(mask.sum(), 1):
                break
        rolled, q = roll_image(image, k, roll)
        out_images.append(rolled)
        rolls.append(roll)
        box = mask_to_box(turned > 0)
        for ann in by_image.get(int(info["id"]), []):
            r = q @ np.reshape(ann["R"], (3, 3))
            t = q @ np.asarray(ann["t"], dtype=np.float64)
            share = float(turned.sum()) / max(float(mask.sum()), 1.0)
            anns.append({**ann, "bbox": box if box is not None else ann["bbox"], "R": r.reshape(-1).tolist(),
                         "t": t.tolist(), "roll": roll,
                         "visible_fraction": float(ann.get("visible_fraction", 1.0)) * min(share, 1.0),
                         "area": float(turned.sum())})
    return out_images, {**labels, "annotations": anns}, rolls
