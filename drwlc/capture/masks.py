"""The object's masks when a capture gives none, cut from its own geometry.

A person photographs an object standing on a table. Structure from motion (`drwlc.capture.sfm`)
leaves sparse points on the table, the room and the object, and which photo saw each. In the rig
frame (`drwlc.capture.orient`: z up, the origin where the cameras look):

1. the table is the plane through most sparse points near the look-at axis (RANSAC, its normal
   within `MAX_TILT_DEG` of up; `table_plane`);
2. the object's points stand above it, near the axis (`object_points`), and the object's volume
   is their convex hull together with its foot on the table, grown by a margin (`object_volume`);
3. each photo is cut by GrabCut (OpenCV) inside that volume's projection: the object's own
   keypoints in the photo are certain foreground, the other points' keypoints and everything
   outside the projection certain background (`cut`); specks a straggling point leaves are dropped.

Measured on the person-style capture (`drwlc.capture.demo.make_person_capture`, docs/experiments.md):
mask IoU 0.942 mean against the renderer's masks. Also certain background wherever the table
plane explains a pixel (other photos warped through the plane's homography agree on its colour):
0.940, no better, removed (commit 7f4d84e has it); carving a visual hull from the cut masks and
cutting again lost the wheels a few photos missed in every view (0.83 to 0.91).
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np
from tqdm import tqdm

from drwlc.core.errors import InputError
from drwlc.geometry.intrinsics import FrameCamera, Intrinsics
from drwlc.geometry.pose6d import c2w_to_Rt
from drwlc.geometry.pose6d import project as pose_project

MAX_TILT_DEG = 20.0      # the table's normal lies within this of the cameras' up
TABLE_RADIUS = 0.6       # table points are looked for within this share of the camera distance of the axis
MIN_TABLE_POINTS = 30    # fewer points on the plane: no table found
MIN_OBJECT_POINTS = 8    # fewer points above it: no object found
RANSAC_TRIALS = 500
SPECK_SHARE = 0.05       # parts of a cut smaller than this share of its largest are dropped


@dataclass(frozen=True)
class Plane:
    """Points x with normal . x = offset (normal a unit vector, pointing up)."""

    normal: np.ndarray
    offset: float
    inliers: int = 0

    def height(self, x: np.ndarray) -> np.ndarray:
        return np.asarray(x) @ self.normal - self.offset

    def foot(self, x: np.ndarray) -> np.ndarray:
        return np.asarray(x) - self.height(x)[..., None] * self.normal


def table_plane(points: np.ndarray, scale: float, tolerance: float, seed: int = 0, where: str = "capture") -> Plane:
    """The table under the object (module docstring, step 1) among `points` (P, 3) of the rig frame;
    `scale` the median camera distance, `tolerance` a share of it."""
    near = points[np.hypot(points[:, 0], points[:, 1]) < TABLE_RADIUS * scale]
    if len(near) < MIN_TABLE_POINTS:
        raise InputError(f"{where}: {len(near)} sparse points near where the cameras look, too few to find the table "
                         "the object stands on: give the table texture, or give masks (a masks/ folder)")
    rng = np.random.default_rng(seed)
    tol = tolerance * scale
    best = (0, None)
    for _ in range(RANSAC_TRIALS):
        a, b, c = near[rng.choice(len(near), 3, replace=False)]
        n = np.cross(b - a, c - a)
        if np.linalg.norm(n) < 1e-12:
            continue
        n = n / np.linalg.norm(n)
        n = n if n[2] >= 0 else -n
        if n[2] < np.cos(np.radians(MAX_TILT_DEG)):
            continue
        count = int((np.abs((near - a) @ n) < tol).sum())
        if count > best[0]:
            best = (count, (n, a))
    if best[1] is None or best[0] < MIN_TABLE_POINTS:
        raise InputError(f"{where}: no table plane under the object among the sparse points ({best[0]} points on the "
                         f"best plane): stand the object on a flat, textured surface, or give masks (a masks/ folder)")
    n, a = best[1]
    inl = near[np.abs((near - a) @ n) < tol]
    centre = inl.mean(0)
    normal = np.linalg.svd(inl - centre, full_matrices=False)[2][2]
    normal = normal if normal[2] >= 0 else -normal
    return Plane(normal, float(normal @ centre), len(inl))


def object_points(points: np.ndarray, plane: Plane, scale: float, min_height: float, radius: float,
                  where: str = "capture") -> np.ndarray:
    """The indices of the object's sparse points (module docstring, step 2): above the table by
    `min_height` and within `radius` of the look-at axis (shares of the camera distance `scale`),
    without the stragglers farther from their median than three times the median distance."""
    h = plane.height(points)
    axis_dist = np.linalg.norm(np.cross(points, plane.normal), axis=1)
    idx = np.nonzero((h > min_height * scale) & (axis_dist < radius * scale))[0]
    if len(idx) >= MIN_OBJECT_POINTS:
        d = np.linalg.norm(points[idx] - np.median(points[idx], 0), axis=1)
        idx = idx[d <= 3.0 * max(float(np.median(d)), 1e-12)]
    if len(idx) < MIN_OBJECT_POINTS:
        raise InputError(f"{where}: {len(idx)} sparse points on the object above the table, too few to cut it out: "
                         "fill more of each photo with the object, or give masks (a masks/ folder)")
    return idx


def object_volume(points: np.ndarray, plane: Plane, margin: float) -> np.ndarray:
    """The vertices (V, 3) of the object's volume: the convex hull of its points and their feet on
    the table, each vertex moved `margin` (scene units) away from the hull's centre."""
    from scipy.spatial import ConvexHull

    both = np.vstack([points, plane.foot(points)])
    verts = both[ConvexHull(both).vertices]
    centre = both.mean(0)
    out = verts - centre
    return centre + out * (1.0 + margin / np.linalg.norm(out, axis=1, keepdims=True).clip(min=1e-12))


def footprint_length(feet: np.ndarray) -> float:
    """The longest side of the object's footprint on the table (its points' feet (P, 3)): their
    extent along their principal axes, from the 2nd to the 98th percentile (a straggler or two
    would lengthen the plain extent by half on the test capture: 0.69 against 0.46; truth 0.445)."""
    centred = feet - feet.mean(0)
    along = centred @ np.linalg.svd(centred, full_matrices=False)[2].T
    return float((np.percentile(along, 98, axis=0) - np.percentile(along, 2, axis=0)).max())


def project(points: np.ndarray, c2w: np.ndarray, camera: Intrinsics) -> tuple[np.ndarray, np.ndarray]:
    """Pixel positions (..., 2) of rig-frame `points` in a camera at `c2w` (OpenCV's integer pixel
    centres, for OpenCV's drawing) and their depths."""
    r, t = c2w_to_Rt(c2w)
    x = np.asarray(points, dtype=np.float64) @ r.T + t
    z = x[..., 2]
    safe = np.where(np.abs(z) < 1e-12, 1e-12, z)
    return pose_project(np.concatenate([x[..., :2], safe[..., None]], -1), camera) - 0.5, z


def cut(image: np.ndarray, region: np.ndarray, fg_xy: np.ndarray, bg_xy: np.ndarray, iterations: int) -> np.ndarray:
    """GrabCut of `image` (uint8 RGB) inside `region` (module docstring, step 3) with the `fg_xy`
    and `bg_xy` keypoints (OpenCV pixels) as seeds; a bool mask."""
    h, w = region.shape
    labels = np.where(region, cv2.GC_PR_FGD, cv2.GC_BGD).astype(np.uint8)
    for xy, value, r in ((bg_xy, cv2.GC_BGD, 1), (fg_xy, cv2.GC_FGD, 2)):
        for x, y in np.round(xy).astype(int):
            if 0 <= x < w and 0 <= y < h and (value == cv2.GC_FGD or region[y, x]):
                cv2.circle(labels, (int(x), int(y)), r, int(value), -1)
    if not np.isin(labels, (cv2.GC_FGD, cv2.GC_PR_FGD)).any():
        return np.zeros((h, w), bool)
    ys, xs = np.nonzero(region | (labels == cv2.GC_FGD))
    pad = 8
    y0, y1 = max(ys.min() - pad, 0), min(ys.max() + pad + 1, h)
    x0, x1 = max(xs.min() - pad, 0), min(xs.max() + pad + 1, w)
    crop = np.ascontiguousarray(labels[y0:y1, x0:x1])
    bgd, fgd = np.zeros((1, 65)), np.zeros((1, 65))
    cv2.grabCut(np.ascontiguousarray(image[y0:y1, x0:x1, ::-1]), crop, None, bgd, fgd, iterations,
                cv2.GC_INIT_WITH_MASK)
    out = np.zeros((h, w), bool)
    out[y0:y1, x0:x1] = (crop == cv2.GC_FGD) | (crop == cv2.GC_PR_FGD)
    return without_specks(out)


def without_specks(mask: np.ndarray, share: float = SPECK_SHARE) -> np.ndarray:
    """`mask` without its connected parts smaller than `share` of the largest: a straggling
    object point's certain-foreground seed on the table leaves such a speck."""
    count, labels, stats, _ = cv2.connectedComponentsWithStats(mask.astype(np.uint8), connectivity=8)
    if count <= 2:
        return mask
    areas = stats[1:, cv2.CC_STAT_AREA]
    keep = np.concatenate([[False], areas >= share * areas.max()])
    return keep[labels]


def _work_camera(camera: FrameCamera, size: int) -> tuple[Intrinsics, float]:
    k = camera.intrinsics
    s = min(1.0, size / max(k.width, k.height))
    return (k if s == 1.0 else k.scaled(s)), s


def _distortion(camera: FrameCamera) -> np.ndarray | None:
    return None if camera.distortion is None else np.asarray(camera.distortion, dtype=np.float64)


def geometry_masks(images: list, camera: FrameCamera, c2ws: np.ndarray, points: np.ndarray, observations: list,
                   cfg, progress: bool = True, where: str = "capture") -> tuple[list, dict]:
    """Masks (float32 (H, W) in [0, 1], each photo's own size) of the object in `images` (uint8
    RGB of one `camera`) with rig-frame poses `c2ws` (N, 4, 4), sparse `points` (P, 3, rig frame)
    and `observations` (per photo: point indices, COLMAP pixel xy) by the module docstring's
    steps with `cfg` (`drwlc.capture.config.SegmentConfig`), and a report."""
    scale = float(np.median(np.linalg.norm(c2ws[:, :3, 3], axis=1)))
    plane = table_plane(points, scale, cfg.table_tolerance, where=where)
    obj = object_points(points, plane, scale, cfg.min_height, cfg.object_radius, where=where)
    is_obj = np.zeros(len(points), bool)
    is_obj[obj] = True
    volume = object_volume(points[obj], plane, cfg.hull_margin * scale)
    work, s = _work_camera(camera, cfg.work_size)
    dist = _distortion(camera)
    k_full = camera.intrinsics.opencv_matrix()
    small = []
    for img in images:
        if dist is not None:  # the volume projects by the pinhole model: undistort first
            img = cv2.undistort(img, k_full, dist)
        small.append(img if s == 1.0 else cv2.resize(img, (work.width, work.height), interpolation=cv2.INTER_AREA))
    masks, areas = [], []
    grow = np.ones((2 * cfg.region_px + 1,) * 2, np.uint8)
    for i in tqdm(range(len(images)), desc="masks from geometry", unit="photo", disable=not progress):
        uv, z = project(volume, c2ws[i], work)
        region = np.zeros((work.height, work.width), np.uint8)
        if (z > 0).all():
            cv2.fillConvexPoly(region, cv2.convexHull(np.round(uv).astype(np.int32)), 1)
        else:  # the camera stands inside the volume's reach: the whole photo may be the object
            region[:] = 1
        region = cv2.dilate(region, grow) > 0
        idx, xy = observations[i]
        xy = xy - 0.5  # COLMAP's pixel centres are at +0.5
        if dist is not None and len(xy):
            xy = cv2.undistortPoints(xy.reshape(-1, 1, 2), k_full, dist, P=k_full).reshape(-1, 2)
        xy = xy * s + 0.5 * (s - 1.0)  # OpenCV pixel centres, at the working size
        mask = cut(small[i], region, xy[is_obj[idx]], xy[~is_obj[idx]], cfg.grabcut_iterations)
        masks.append(_full_size(mask, camera, work, s, dist))
        areas.append(float(mask.mean()))
    median_area = float(np.median(areas))
    report = {"from": "geometry", "table_points": plane.inliers, "table_normal": plane.normal.tolist(),
              "object_points": int(len(obj)), "object_height": float(np.percentile(plane.height(points[obj]), 98)),
              "object_size": footprint_length(plane.foot(points[obj])),
              "mask_area_share_median": median_area,
              "small_masks": [i for i, a in enumerate(areas) if a < 0.3 * median_area]}
    return masks, report


def _full_size(mask: np.ndarray, camera: FrameCamera, work: Intrinsics, s: float, dist) -> np.ndarray:
    """A working-size, undistorted bool mask as float32 at the photo's own size and distortion."""
    soft = mask.astype(np.float32)
    k = camera.intrinsics
    if s != 1.0:
        soft = cv2.resize(soft, (k.width, k.height), interpolation=cv2.INTER_LINEAR)
    if dist is not None:  # each photo pixel samples the undistorted mask where its ray lands
        k_full = k.opencv_matrix()
        yy, xx = np.mgrid[:k.height, :k.width].astype(np.float64)
        und = cv2.undistortPoints(np.stack([xx, yy], -1).reshape(-1, 1, 2), k_full, dist, P=k_full).reshape(
            k.height, k.width, 2).astype(np.float32)
        soft = cv2.remap(soft, und[..., 0], und[..., 1], cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT)
    return np.clip(soft, 0.0, 1.0)
