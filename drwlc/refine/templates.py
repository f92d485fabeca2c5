"""Viewpoint hypotheses by template matching: NerfTree renders over a viewpoint grid against the crop.

A detector whose viewpoint head has not learnt an object gives the refiner a start about 90
degrees off (the kuka's theta is at chance: reports/objects.md), which no local refinement
recovers, and even a head that has learnt it confuses look-alike sides. The NerfTree renders
the object from anywhere, so the coarse viewpoint can also be found without the detector, as template-based
pose systems find it (GigaPose's and MegaPose's coarse stages match the crop against renders of
a viewpoint grid): `TemplateBank` renders the grid once (theta every `theta_step` degrees, phi
from 0 to 90 every `phi_step`, roll 0, the object filling the view), each render cropped to its
silhouette's square and shrunk to `size` x `size`; `hypotheses` crops the test image the same
way about the detection's box and ranks the templates by their masked normalised
cross-correlation with it, colour and image gradients alike, over the template's own
silhouette only (clutter around the object does not count). The best few viewpoints, a
separation apart, become the refiner's extra starts (`refine.template_starts`); the refiner's
score, not the match, decides among them.

A detector's box in clutter is often loose or off-centre (box IoU 0.5-0.85 for four objects in
ten on the clutter sets), and a crop about it no longer lines up with any template: the match
is also tried about boxes scaled and shifted from the detection's (`jittered_boxes`), each
template keeping its best (measured in docs/experiments.md, "The template match about loose boxes").
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from drwlc.geometry.intrinsics import Intrinsics
from drwlc.geometry.pose6d import pose_to_Rt
from drwlc.geometry.viewpoint import camera_position

TEMPLATE_RENDER_PX = 64   # the renders' size before the crop: the templates are smaller still
TEMPLATE_FOV_DEG = 30.0
TEMPLATE_FILL = 0.8       # the object's bounding sphere, as a share of the render's half-width


def square_crop(image: np.ndarray, box, size: int) -> np.ndarray:
    """The square of side max(w, h) centred on `box` (x, y, w, h in pixels) of a float image
    (H, W, C), edges replicated where it leaves the image, resampled to (size, size, C)."""
    x, y, w, h = (float(b) for b in box)
    scale = max(w, h, 1.0) / size
    # dst pixel centre p (from the square's centre) samples src (continuous) c + scale p; pixel
    # indices sit 0.5 below continuous coordinates on both sides.
    centre = np.array([x + w / 2, y + h / 2])
    offset = centre - 0.5 + scale * np.full(2, 0.5 - size / 2)
    src = cv2.GaussianBlur(image, (0, 0), 0.5 * scale) if scale > 1.5 else image
    m = np.array([[scale, 0.0, offset[0]], [0.0, scale, offset[1]]])
    out = cv2.warpAffine(src.astype(np.float32), m, (size, size), flags=cv2.INTER_LINEAR | cv2.WARP_INVERSE_MAP,
                         borderMode=cv2.BORDER_REPLICATE)
    return out.reshape(size, size, -1)


def features(crop: np.ndarray) -> np.ndarray:
    """A crop (S, S, 3) -> (S * S, 5): colour and the grey level's x and y gradients (edges and
    texture, unchanged by a colour offset), the gradients weighted as much as a colour channel."""
    grey = crop.mean(-1)
    gx = cv2.Sobel(grey, cv2.CV_32F, 1, 0, ksize=3) / 4.0
    gy = cv2.Sobel(grey, cv2.CV_32F, 0, 1, ksize=3) / 4.0
    return np.concatenate([crop, gx[..., None], gy[..., None]], -1).reshape(-1, 5)


def jittered_boxes(box, scales=(1.0,), shift: float = 0.0) -> list[tuple[float, float, float, float]]:
    """`box` (x, y, w, h) scaled about its centre by each of `scales` and, with a `shift` (a share
    of its larger side), each also moved by it left, right, up and down: the unchanged box first."""
    x, y, w, h = (float(b) for b in box)
    cx, cy, step = x + w / 2, y + h / 2, shift * max(w, h)
    moves = [(0.0, 0.0)] + ([(step, 0.0), (-step, 0.0), (0.0, step), (0.0, -step)] if shift else [])
    ordered = sorted(scales, key=lambda s: abs(s - 1.0))
    return [(cx + dx - s * w / 2, cy + dy - s * h / 2, s * w, s * h) for s in ordered for dx, dy in moves]


def _view_directions(viewpoints: np.ndarray) -> np.ndarray:
    """(N, 2) theta, phi in degrees -> unit camera directions (N, 3) from the object."""
    return camera_position(viewpoints[:, 0], viewpoints[:, 1], np.ones(len(viewpoints)))


@dataclass
class TemplateBank:
    """Templates of one object: viewpoints (N, 2) theta, phi in degrees; weights (N, P), each
    row the template's silhouette summing to 1; centred (N, P * F), each template's features
    less their weighted mean, times its weights, divided by its weighted spread."""

    viewpoints: np.ndarray
    weights: np.ndarray
    centred: np.ndarray
    size: int

    @classmethod
    def render(cls, renderer, theta_step: float, phi_step: float, size: int) -> "TemplateBank":
        """The templates of a `drwlc.nerf.render.Renderer`'s object over the viewpoint grid."""
        from drwlc.refine.render import render_pose

        lo, hi = renderer.occupancy.aabb.numpy().astype(np.float64)
        # The views look at the origin: the sphere about it that holds the box's corners.
        radius = float(np.linalg.norm(np.maximum(np.abs(lo), np.abs(hi))))
        intr = Intrinsics.from_fov(TEMPLATE_RENDER_PX, TEMPLATE_FOV_DEG)
        gamma = radius / (TEMPLATE_FILL * np.tan(np.radians(TEMPLATE_FOV_DEG / 2)))
        views, weights, centred = [], [], []
        for phi in np.arange(0.0, 90.0 + 1e-6, phi_step):
            for theta in (np.arange(0.0, 360.0 - 1e-6, theta_step) if phi < 90.0 else [0.0]):
                r, t = pose_to_Rt(theta, phi, gamma, 0.0, intr.cx, intr.cy, intr)
                rgb, alpha = render_pose(renderer, r, t, intr)
                ys, xs = np.nonzero(alpha > 0.5)
                if len(xs) < 4:
                    continue
                box = (xs.min(), ys.min(), xs.max() + 1 - xs.min(), ys.max() + 1 - ys.min())
                a = square_crop(alpha[..., None], box, size)[..., 0].clip(0, 1)
                # Premultiplied on black: back to the object's colour where it covers the pixel.
                colour = square_crop(rgb, box, size) / np.maximum(a[..., None], 1e-3)
                w = (a * (a > 0.5)).reshape(-1)
                f = features(colour.clip(0, 1).astype(np.float32))
                w = w / max(w.sum(), 1e-9)
                c = (f - w @ f) * w[:, None]
                spread = np.sqrt(max(float((c * (f - w @ f)).sum()), 1e-12))
                views.append((theta, phi))
                weights.append(w)
                centred.append((c / spread).reshape(-1))
        return cls(np.array(views, np.float64), np.array(weights, np.float32), np.array(centred, np.float32), size)

    def scores(self, image: np.ndarray, box) -> np.ndarray:
        """Normalised cross-correlation (N,) in [-1, 1] of every template with the crop of a float
        image (H, W, 3) about `box` (`square_crop`), over each template's silhouette."""
        f = features(square_crop(image.astype(np.float32), box, self.size))  # (P, F)
        mean = self.weights @ f                                                         # (N, F)
        spread = np.sqrt(np.maximum(self.weights @ (f * f).sum(-1) - (mean * mean).sum(-1), 1e-12))
        return (self.centred @ f.reshape(-1)) / spread

    def nearest(self, theta: float, phi: float) -> int:
        """The index of the template whose viewing direction is nearest (theta, phi) degrees."""
        return int(np.argmax(_view_directions(self.viewpoints) @ camera_position(theta, phi, 1.0)))

    def match(self, image: np.ndarray, box, scales=(1.0,), shift: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
        """Every template's best score (N,) over the crop about each of the `jittered_boxes` of
        `box`, and the box (N, 4) it had there."""
        boxes = np.asarray(jittered_boxes(box, scales, shift), np.float64)  # (B, 4)
        s = np.stack([self.scores(image, b) for b in boxes])               # (B, N)
        return s.max(0), boxes[s.argmax(0)]

    def hypotheses(self, image: np.ndarray, box, k: int, separation_deg: float, scored=None, scales=(1.0,),
                   shift: float = 0.0) -> list[dict]:
        """The `k` best viewpoints [{theta, phi, match, box}] for the object in `box`, best first,
        each more than `separation_deg` of viewing direction from those before it; the crop is
        matched about each of the boxes `jittered_boxes` makes with `scales` and `shift`, and a
        template keeps its best box (`match`, or `scored`, its result when already computed)."""
        s, boxes = self.match(image, box, scales, shift) if scored is None else scored
        dirs = _view_directions(self.viewpoints)
        cos_sep = np.cos(np.radians(separation_deg))
        out, taken = [], []
        for i in np.argsort(-s, kind="stable"):
            if len(out) == k:
                break
            if any(float(dirs[i] @ dirs[j]) > cos_sep for j in taken):
                continue
            taken.append(i)
            out.append({"theta": float(self.viewpoints[i, 0]), "phi": float(self.viewpoints[i, 1]),
                        "match": float(s[i]), "box": [round(float(b), 2) for b in boxes[i]]})
        return out
