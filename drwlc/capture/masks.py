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
   outside the projection certain background, and so is every pixel the table plane explains:
   the table seen from `table_views` other photos and warped into this one through the plane's
   homography has the same colour there (the object, standing above the plane, does not), unless
   the pixel's table point lies under the object, where the object hides the table alike from
   every side (`table_consistency`).

Measured on the person-style capture (`drwlc.capture.demo.make_person_capture`, docs/experiments.md):
GrabCut from the keypoints alone reached mask IoU 0.921 against the renderer's masks, with the
table plane's check 0.927; carving a visual hull from the cut masks and cutting again lost the
wheels a few photos missed in every view (0.83 to 0.91).
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np
from tqdm import tqdm

from drwlc.core.errors import InputError
from drwlc.geometry.intrinsics import FrameCamera, Intrinsics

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


def opencv_pose(c2w: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(R, t) with x_cam = R x + t in OpenCV's camera axes, of an OpenGL camera-to-world."""
    r = c2w[:3, :3] @ np.diag([1.0, -1.0, -1.0])
    return r.T, -r.T @ c2w[:3, 3]


def project(points: np.ndarray, c2w: np.ndarray, k: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Pixel positions (..., 2) with OpenCV's integer pixel centres (K `k` OpenCV's) and depths."""
    r, t = opencv_pose(c2w)
    x = points @ r.T + t
    z = x[..., 2]
    uv = x[..., :2] / np.where(np.abs(z) < 1e-12, 1e-12, z)[..., None]
    return uv * [k[0, 0], k[1, 1]] + [k[0, 2], k[1, 2]], z


def plane_homography(plane: Plane, c2w_ref: np.ndarray, c2w_other: np.ndarray, k: np.ndarray) -> np.ndarray:
    """H with x_other ~ H x_ref for the points of `plane` (pixels in the OpenCV convention, K `k`)."""
    r_ref, t_ref = opencv_pose(c2w_ref)
    r_oth, t_oth = opencv_pose(c2w_other)
    r = r_oth @ r_ref.T
    t = t_oth - r @ t_ref
    m = r_ref @ plane.normal
    d = plane.offset + plane.normal @ (r_ref.T @ t_ref)
    return k @ (r + np.outer(t, m) / d) @ np.linalg.inv(k)


def spread_views(c2ws: np.ndarray, i: int, count: int, min_angle_deg: float) -> list[int]:
    """`count` other cameras at least `min_angle_deg` from camera `i` as seen from the origin,
    spread out (farthest-point sampling from the nearest of them)."""
    dirs = c2ws[:, :3, 3] / np.linalg.norm(c2ws[:, :3, 3], axis=1, keepdims=True).clip(min=1e-12)
    angle = np.degrees(np.arccos(np.clip(dirs @ dirs[i], -1.0, 1.0)))
    pool = [j for j in np.argsort(angle) if j != i and angle[j] >= min_angle_deg]
    if not pool:
        return []
    chosen = [pool[0]]
    while len(chosen) < min(count, len(pool)):
        gap = np.min([np.arccos(np.clip(dirs[pool] @ dirs[c], -1.0, 1.0)) for c in chosen], axis=0)
        chosen.append(pool[int(np.argmax(gap))])
    return [int(j) for j in chosen]


def table_consistency(i: int, images: list, c2ws: np.ndarray, k: np.ndarray, plane: Plane, views: int,
                      min_angle: float) -> np.ndarray | None:
    """(H, W) float: per pixel of photo `i`, the median over `views` other photos of their colour
    difference (share of full scale, a 3 x 3 mean) once warped into it through the table plane."""
    others = spread_views(c2ws, i, views, min_angle)
    if not others:
        return None
    ref = images[i].astype(np.float32) / 255.0
    h, w = ref.shape[:2]
    diffs = []
    for j in others:
        hom = plane_homography(plane, c2ws[i], c2ws[j], k)
        warped = cv2.warpPerspective(images[j].astype(np.float32) / 255.0, hom, (w, h),
                                     flags=cv2.INTER_LINEAR | cv2.WARP_INVERSE_MAP, borderMode=cv2.BORDER_CONSTANT,
                                     borderValue=(4.0, 4.0, 4.0))  # outside the other photo: never consistent
        diffs.append(cv2.blur(np.abs(warped - ref).mean(-1), (3, 3)))
    return np.median(np.stack(diffs), 0)


def under_object(plane: Plane, volume: np.ndarray, c2w: np.ndarray, k: np.ndarray, shape) -> np.ndarray:
    """(H, W) bool: the pixels whose ray meets the table inside the object volume's footprint."""
    from scipy.spatial import Delaunay

    e1 = np.cross(plane.normal, [1.0, 0.0, 0.0] if abs(plane.normal[0]) < 0.9 else [0.0, 1.0, 0.0])
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(plane.normal, e1)
    foot = plane.foot(volume)
    footprint = Delaunay(np.stack([foot @ e1, foot @ e2], 1))
    h, w = shape
    yy, xx = np.mgrid[:h, :w].astype(np.float64)
    r, _ = opencv_pose(c2w)
    rays = np.stack([(xx - k[0, 2]) / k[0, 0], (yy - k[1, 2]) / k[1, 1], np.ones_like(xx)], -1) @ r
    origin = c2w[:3, 3]
    along = -plane.height(origin) / np.where(np.abs(rays @ plane.normal) < 1e-12, -1e-12, rays @ plane.normal)
    hit = origin + along[..., None] * rays
    inside = footprint.find_simplex(np.stack([hit @ e1, hit @ e2], -1).reshape(-1, 2)).reshape(h, w) >= 0
    return inside | (along <= 0)


def cut(image: np.ndarray, region: np.ndarray, fg_xy: np.ndarray, bg_xy: np.ndarray, table: np.ndarray | None,
        iterations: int) -> np.ndarray:
    """GrabCut of `image` (uint8 RGB) inside `region` (module docstring, step 3): `fg_xy`, `bg_xy`
    keypoints (OpenCV pixels) and `table` (bool, certain background) as seeds; a bool mask."""
    h, w = region.shape
    labels = np.where(region, cv2.GC_PR_FGD, cv2.GC_BGD).astype(np.uint8)
    if table is not None:
        labels[table & region] = cv2.GC_BGD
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
    k = work.opencv_matrix()
    dist = _distortion(camera)
    k_full = camera.intrinsics.opencv_matrix()
    small = []
    for img in images:
        if dist is not None:  # the plane's homography holds between pinhole images: undistort first
            img = cv2.undistort(img, k_full, dist)
        small.append(img if s == 1.0 else cv2.resize(img, (work.width, work.height), interpolation=cv2.INTER_AREA))
    masks, areas = [], []
    grow = np.ones((2 * cfg.region_px + 1,) * 2, np.uint8)
    for i in tqdm(range(len(images)), desc="masks from geometry", unit="photo", disable=not progress):
        uv, z = project(volume, c2ws[i], k)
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
        table = table_consistency(i, small, c2ws, k, plane, cfg.table_views, cfg.table_min_angle)
        certain_bg = None
        if table is not None:
            certain_bg = (table < cfg.table_threshold) & ~under_object(plane, volume, c2ws[i], k, region.shape)
        mask = cut(small[i], region, xy[is_obj[idx]], xy[~is_obj[idx]], certain_bg, cfg.grabcut_iterations)
        masks.append(_full_size(mask, camera, work, s, dist))
        areas.append(float(mask.mean()))
    median_area = float(np.median(areas))
    report = {"from": "geometry", "table_points": plane.inliers, "table_normal": plane.normal.tolist(),
              "object_points": int(len(obj)), "object_height": float(plane.height(points[obj]).max()),
              "object_size": float(np.ptp(plane.foot(points[obj]), axis=0).max()),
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
