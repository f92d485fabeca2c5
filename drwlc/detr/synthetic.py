"""A tiny synthetic stand-in for the label_boxes output, for tests and smoke runs.

`write_synthetic_renders` draws n square images of one coloured rectangle (the
"object") on white with its 8-bit alpha map, in the label_boxes layout
(``images/NNNNNN.png``, ``alpha/NNNNNN.png`` and a COCO ``labels.json`` whose
annotations carry theta, phi, gamma). The pose is tied to the picture so a model
can learn it: the hue follows theta, the aspect ratio follows phi and the size
follows 1 / gamma, as for a real object seen closer.
"""

from __future__ import annotations

import colorsys
from pathlib import Path

import numpy as np

from drwlc.core.io import write_png
from drwlc.formats.coco import CocoBuilder
from drwlc.geometry.boxes import mask_to_box


def synthetic_render(theta: float, phi: float, gamma: float, size: int, rng: np.random.Generator,
                     gamma_ref: float = 1.3) -> tuple[np.ndarray, np.ndarray]:
    """One (rgb uint8 (size, size, 3), alpha uint8 (size, size)) render of the rectangle."""
    side = 0.3 * size * gamma_ref / gamma
    w, h = side, side * (0.4 + 0.6 * phi / 90.0)
    cx, cy = rng.uniform(w / 2 + 1, size - w / 2 - 1), rng.uniform(h / 2 + 1, size - h / 2 - 1)
    ys, xs = np.mgrid[0:size, 0:size] + 0.5
    # Soft edges: coverage of each pixel by the rectangle (box filter), like an antialiased render.
    cover_x = np.clip(np.minimum(xs + 0.5, cx + w / 2) - np.maximum(xs - 0.5, cx - w / 2), 0, 1)
    cover_y = np.clip(np.minimum(ys + 0.5, cy + h / 2) - np.maximum(ys - 0.5, cy - h / 2), 0, 1)
    alpha = cover_x * cover_y
    colour = np.array(colorsys.hsv_to_rgb(theta / 360.0, 0.9, 0.8))
    rgb = alpha[..., None] * colour + (1 - alpha[..., None]) * 1.0
    return (np.round(rgb * 255).astype(np.uint8), np.round(alpha * 255).astype(np.uint8))


def write_synthetic_renders(root: str | Path, n: int, size: int = 64, seed: int = 0,
                            gamma_range: tuple[float, float] = (1.1, 1.6)) -> Path:
    """Write n synthetic renders under root; returns the path of labels.json."""
    root = Path(root)
    rng = np.random.default_rng(seed)
    coco = CocoBuilder(info={"description": "synthetic renders"})
    for i in range(n):
        theta, phi, gamma = rng.uniform(0, 360), rng.uniform(0, 90), rng.uniform(*gamma_range)
        rgb, alpha = synthetic_render(theta, phi, gamma, size, rng)
        name, alpha_name = f"images/{i:06d}.png", f"alpha/{i:06d}.png"
        write_png(root / name, rgb)
        write_png(root / alpha_name, alpha)
        image_id = coco.add_image(name, size, size, alpha_file=alpha_name)
        coco.add_annotation(image_id, mask_to_box(alpha > 127), theta, phi, gamma)
    coco.write(root / "labels.json")
    return root / "labels.json"
