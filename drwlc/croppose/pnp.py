"""Pose from a detection's crop: CoordNet's visible mask and object coordinates, then PnP.

The crop is cut from the original image (`crop_window`: the box's larger side grown by the
margin, resampled to the model's size); each confident output cell is a 2D-3D correspondence,
its centre mapped back to the image's pixels, so OpenCV's RANSAC PnP with the image's own
intrinsics gives the full pose, roll included, and any visible part of the object votes.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np
import torch

from drwlc.croppose.config import CropPoseConfig
from drwlc.croppose.model import CoordNet
from drwlc.croppose.views import CropWindow, crop_window
from drwlc.geometry.intrinsics import Intrinsics
from drwlc.training.checkpoint import read_checkpoint, save_checkpoint

FORMAT = "drwlc-crop-pose-1"


def cut_crop(image: np.ndarray, window: CropWindow, size: int) -> np.ndarray:
    """The window of an image (H, W, 3), uint8 or float, resampled to (size, size, 3) of its
    dtype: area-averaged first where it shrinks (a crop of a large object is not aliased),
    the border replicated where the window leaves the image."""
    h, w = image.shape[:2]
    ax, ay = max(int(math.floor(window.x0)) - 1, 0), max(int(math.floor(window.y0)) - 1, 0)
    bx = min(int(math.ceil(window.x0 + window.side)) + 1, w)
    by = min(int(math.ceil(window.y0 + window.side)) + 1, h)
    if bx - ax < 2 or by - ay < 2:
        ax, ay, bx, by = 0, 0, w, h
    sub = image[ay:by, ax:bx]
    k = window.side / size  # image pixels a crop pixel
    sx = sy = 1.0
    if k > 1.5:
        nw, nh = max(2, int(round((bx - ax) / k))), max(2, int(round((by - ay) / k)))
        sx, sy = nw / (bx - ax), nh / (by - ay)
        sub = cv2.resize(np.ascontiguousarray(sub), (nw, nh), interpolation=cv2.INTER_AREA)
    # dst pixel centre j + 0.5 <- image u = x0 + (j + 0.5) k, in the resized sub-image (u - ax) sx;
    # OpenCV's pixel centres are integers.
    m = np.array([[k * sx, 0.0, (window.x0 - ax) * sx + 0.5 * k * sx - 0.5],
                  [0.0, k * sy, (window.y0 - ay) * sy + 0.5 * k * sy - 0.5]])
    return cv2.warpAffine(np.ascontiguousarray(sub), m, (size, size), flags=cv2.INTER_LINEAR | cv2.WARP_INVERSE_MAP,
                          borderMode=cv2.BORDER_REPLICATE)


@dataclass
class CropPose:
    """One detection's crop pose: R (3, 3), t (3,), the RANSAC inliers and the confident cells."""

    r: np.ndarray
    t: np.ndarray
    inliers: int
    points: int


def save_model(path, model: CoordNet, centre, scale, cfg: CropPoseConfig, symmetry=None) -> None:
    """The crop_pose stage's model.pt: the weights, the coordinate normalisation and the config."""
    from drwlc.core.config import to_dict

    save_checkpoint(path, {"format": FORMAT, "config": to_dict(cfg), "model": model.state_dict(),
                           "coord_centre": np.asarray(centre).tolist(), "coord_scale": np.asarray(scale).tolist(),
                           "symmetry": symmetry})


class CropPoseEstimator:
    """A trained CoordNet with its coordinate normalisation and the PnP knobs."""

    def __init__(self, model: CoordNet, centre: np.ndarray, scale: np.ndarray, cfg: CropPoseConfig):
        self.model, self.cfg = model.eval(), cfg
        self.centre, self.scale = np.asarray(centre, np.float64), np.asarray(scale, np.float64)

    @classmethod
    def load(cls, path) -> "CropPoseEstimator":
        from drwlc.core.config import from_params

        state = read_checkpoint(path, (FORMAT,), "crop pose model")
        cfg = from_params(CropPoseConfig, state["config"], "crop_pose")
        model = CoordNet(cfg.channels)
        model.load_state_dict(state["model"])
        return cls(model, np.array(state["coord_centre"]), np.array(state["coord_scale"]), cfg)

    def predict(self, crops: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """uint8 crops (B, S, S, 3) -> visible probability (B, G, G) and object points (B, G, G, 3)."""
        x = torch.from_numpy(np.ascontiguousarray(crops)).permute(0, 3, 1, 2).float() / 255.0
        with torch.no_grad():
            logits, coords = self.model(x)
        points = coords.permute(0, 2, 3, 1).numpy().astype(np.float64) * self.scale + self.centre
        return torch.sigmoid(logits).numpy(), points

    def crop(self, image: np.ndarray, box) -> tuple[np.ndarray, CropWindow]:
        """The model's input for a detection box [x, y, w, h] of a uint8 image, and its window."""
        window = crop_window(box, self.cfg.margin)
        return cut_crop(image, window, self.cfg.size), window

    def pose(self, image: np.ndarray, box, intr: Intrinsics) -> CropPose | None:
        """The pose of the object in box [x, y, w, h] of a uint8 RGB image, or None when too few
        cells are confident or RANSAC finds no pose in front of the camera."""
        crop, window = self.crop(image, box)
        prob, points = self.predict(crop[None])
        return solve_pnp(prob[0], points[0], window, self.cfg.size, intr, self.cfg)


def solve_pnp(prob: np.ndarray, points: np.ndarray, window: CropWindow, size: int, intr: Intrinsics,
              cfg: CropPoseConfig) -> CropPose | None:
    """RANSAC PnP (EPnP hypotheses, Levenberg-Marquardt on the inliers) on the cells of a
    (G, G) grid whose visible probability exceeds `cfg.min_confidence`."""
    g = prob.shape[0]
    keep = prob > cfg.min_confidence
    if keep.sum() < cfg.min_points:
        return None
    rows, cols = np.nonzero(keep)
    cell = size / g
    u, v = window.to_image((cols + 0.5) * cell, (rows + 0.5) * cell, size)
    image_points = np.stack([u - 0.5, v - 0.5], -1)  # OpenCV's integer pixel centres
    object_points = points[rows, cols]
    k = intr.opencv_matrix()
    px = cfg.ransac_px * cell * window.side / size
    ok, rvec, tvec, inliers = cv2.solvePnPRansac(object_points, image_points, k, None,
                                                 iterationsCount=cfg.ransac_iterations, reprojectionError=px,
                                                 confidence=0.999, flags=cv2.SOLVEPNP_EPNP)
    if not ok or inliers is None or len(inliers) < 4:
        return None
    inliers = inliers[:, 0]
    rvec, tvec = cv2.solvePnPRefineLM(object_points[inliers], image_points[inliers], k, None, rvec, tvec)
    r, _ = cv2.Rodrigues(rvec)
    t = tvec[:, 0]
    if t[2] <= 0:
        return None
    return CropPose(r, t, int(len(inliers)), int(len(rows)))
