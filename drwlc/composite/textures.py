"""Procedural textures: images drawn from numbers alone, for backgrounds and occluders.

The backgrounds stage's photos come from one room generator (or a user's photos); a model trained
on them alone learns that generator. These textures cover far more of what a camera may see
behind, over or beside the object: value noise at several scales, stripes, checkers, linear and
radial gradients, random polygons and flat random colours, and blends of two of them (the crop
pose model's backgrounds and occluders, `drwlc.croppose.augment`; the demo object's surfaces,
`drwlc.capture.demo`). Nothing here reads a file: photographs shipped inside Python packages
(scikit-image's data module, matplotlib's sample_data, sklearn's images) are reserved for
evaluation and are never a training input.

Every function takes the image size and a numpy Generator and returns uint8 RGB (h, w, 3), so
a draw is a function of the generator's state (seeded runs stay reproducible).
"""

from __future__ import annotations

import cv2
import numpy as np

KINDS = ("noise", "stripes", "checkers", "gradient", "polygons", "colour")


def random_colours(rng: np.random.Generator, n: int) -> np.ndarray:
    """`n` random RGB colours (n, 3) float32 in [0, 255], from dull to saturated."""
    hsv = np.stack([rng.uniform(0, 180, n), rng.uniform(0, 255, n), rng.uniform(20, 255, n)], -1)
    return cv2.cvtColor(hsv.astype(np.uint8)[None], cv2.COLOR_HSV2RGB)[0].astype(np.float32)


def _palette(t: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """Map t (h, w) in [0, 1] through a random 2- or 3-colour ramp -> (h, w, 3) float32."""
    colours = random_colours(rng, int(rng.integers(2, 4)))
    stops = np.linspace(0.0, 1.0, len(colours))
    out = np.stack([np.interp(t, stops, colours[:, c]) for c in range(3)], -1)
    return out.astype(np.float32)


def value_noise(h: int, w: int, rng: np.random.Generator) -> np.ndarray:
    """Sum of smooth noise octaves (cells from a few pixels to the whole image) -> (h, w) in [0, 1]."""
    octaves = int(rng.integers(1, 5))
    coarsest = rng.uniform(1.0, 4.0)  # cells across the short side at the coarsest octave
    total = np.zeros((h, w), np.float32)
    weight = 1.0
    for k in range(octaves):
        cells = coarsest * 2.0 ** k * rng.uniform(0.8, 1.25)
        gh, gw = max(2, int(np.ceil(cells * h / min(h, w))) + 1), max(2, int(np.ceil(cells * w / min(h, w))) + 1)
        grid = rng.random((gh, gw)).astype(np.float32)
        total += weight * cv2.resize(grid, (w, h), interpolation=cv2.INTER_CUBIC)
        weight *= rng.uniform(0.35, 0.75)
    total -= total.min()
    return total / max(float(total.max()), 1e-6)


def _rotated_coords(h: int, w: int, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """Pixel coordinates (u, v) rotated by a random angle about the image centre."""
    a = rng.uniform(0, np.pi)
    yy, xx = np.mgrid[0:h, 0:w].astype(np.float32)
    xx -= w / 2
    yy -= h / 2
    return xx * np.cos(a) + yy * np.sin(a), -xx * np.sin(a) + yy * np.cos(a)


def noise(h: int, w: int, rng: np.random.Generator) -> np.ndarray:
    return _palette(value_noise(h, w, rng), rng)


def stripes(h: int, w: int, rng: np.random.Generator) -> np.ndarray:
    """Parallel stripes at a random angle and period, hard-edged or soft."""
    u, _ = _rotated_coords(h, w, rng)
    period = rng.uniform(3.0, max(3.0, 0.6 * max(h, w)))
    wave = 0.5 + 0.5 * np.sin(2 * np.pi * u / period + rng.uniform(0, 2 * np.pi))
    if rng.random() < 0.5:
        wave = (wave > rng.uniform(0.3, 0.7)).astype(np.float32)
    return _palette(wave, rng)


def checkers(h: int, w: int, rng: np.random.Generator) -> np.ndarray:
    """A checkerboard (square or oblong cells) at a random angle, two random colours."""
    u, v = _rotated_coords(h, w, rng)
    cell = rng.uniform(2.0, max(2.0, 0.4 * max(h, w)))
    aspect = rng.uniform(0.5, 2.0)
    board = ((np.floor(u / cell) + np.floor(v / (cell * aspect))) % 2).astype(np.float32)
    colours = random_colours(rng, 2)
    return colours[0] * (1 - board[..., None]) + colours[1] * board[..., None]


def gradient(h: int, w: int, rng: np.random.Generator) -> np.ndarray:
    """A linear ramp at a random angle or a radial one about a random centre."""
    if rng.random() < 0.5:
        u, _ = _rotated_coords(h, w, rng)
        t = (u - u.min()) / max(float(np.ptp(u)), 1e-6)
    else:
        yy, xx = np.mgrid[0:h, 0:w].astype(np.float32)
        cx, cy = rng.uniform(0, w), rng.uniform(0, h)
        r = np.hypot(xx - cx, yy - cy)
        t = r / max(float(r.max()), 1e-6)
    return _palette(np.clip(t, 0, 1), rng)


def polygon_mask(h: int, w: int, rng: np.random.Generator, centre=None, radius: float | None = None) -> np.ndarray:
    """One random polygon (3 to 9 corners, star-shaped about its centre) or ellipse -> (h, w) bool."""
    cx, cy = centre if centre is not None else (rng.uniform(0, w), rng.uniform(0, h))
    radius = radius if radius is not None else rng.uniform(0.05, 0.5) * max(h, w)
    mask = np.zeros((h, w), np.uint8)
    if rng.random() < 0.25:
        axes = (max(1, int(radius * rng.uniform(0.3, 1.0))), max(1, int(radius * rng.uniform(0.3, 1.0))))
        cv2.ellipse(mask, (int(cx), int(cy)), axes, rng.uniform(0, 180), 0, 360, 1, -1)
        return mask > 0
    n = int(rng.integers(3, 10))
    angles = np.sort(rng.uniform(0, 2 * np.pi, n))
    radii = radius * rng.uniform(0.3, 1.0, n)
    pts = np.stack([cx + radii * np.cos(angles), cy + radii * np.sin(angles)], -1)
    cv2.fillPoly(mask, [np.round(pts).astype(np.int32)], 1)
    return mask > 0


def polygons(h: int, w: int, rng: np.random.Generator) -> np.ndarray:
    """Random polygons and ellipses of random colours piled on a random base."""
    out = np.empty((h, w, 3), np.float32)
    out[:] = random_colours(rng, 1)[0]
    for colour in random_colours(rng, int(rng.integers(3, 25))):
        out[polygon_mask(h, w, rng)] = colour
    return out


def colour(h: int, w: int, rng: np.random.Generator) -> np.ndarray:
    """One random colour with a little grain."""
    return random_colours(rng, 1)[0] + rng.normal(0, rng.uniform(0, 12), (h, w, 1)).astype(np.float32)


DRAW = {"noise": noise, "stripes": stripes, "checkers": checkers, "gradient": gradient, "polygons": polygons,
        "colour": colour}


def texture(h: int, w: int, rng: np.random.Generator, kinds=KINDS) -> np.ndarray:
    """A random procedural texture (h, w, 3) uint8 of one of `kinds`, blended with a second one
    through a noise mask or shaded by a noise field half of the time."""
    def one() -> np.ndarray:
        return DRAW[kinds[int(rng.integers(len(kinds)))]](h, w, rng)

    out = one()
    r = rng.random()
    if r < 0.25:
        t = value_noise(h, w, rng)
        m = np.clip((t - rng.uniform(0.3, 0.7)) * rng.uniform(2, 20) + 0.5, 0, 1)[..., None]
        out = out * (1 - m) + one() * m
    elif r < 0.5:
        out = out * (1.0 + rng.uniform(0.1, 0.6) * (value_noise(h, w, rng)[..., None] - 0.5))
    return np.clip(np.round(out), 0, 255).astype(np.uint8)
