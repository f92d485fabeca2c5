"""Poses from photos: structure from motion with pycolmap (COLMAP's SIFT, exhaustive matching,
incremental mapping, one camera for every photo).

`run_sfm` takes a folder of photos and returns the registered frames' camera-to-world matrices
(the NeRF / OpenGL convention, in COLMAP's arbitrary world), the camera as nerfstudio's
transforms.json states it (``fl_x, fl_y, cx, cy, w, h`` in the NeRF pixel convention, which is
COLMAP's: the top-left pixel's centre is (0.5, 0.5); OpenCV's ``k1, k2, p1, p2``), the sparse
points with their colours, and where each photo observed them (for the masks,
`drwlc.capture.masks`). Photos that do not register are listed and skipped; too few photos,
photos of several sizes, too few registered or photos falling apart into disconnected groups
are one-line errors that say what to do.
"""

from __future__ import annotations

import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from tqdm import tqdm

from drwlc.core.errors import InputError
from drwlc.core.io import IMAGE_SUFFIXES
from drwlc.geometry.pose6d import GL_TO_CV

MIN_PHOTOS = 5          # fewer and there is nothing to match
MIN_GROUP = 10          # COLMAP keeps a separate model from this many registered photos (min_model_size)


@dataclass
class SfmResult:
    """What structure from motion found (module docstring)."""

    folder: Path                 # where the photos are
    names: list[str]             # every photo, relative to `folder`, sorted
    registered: list[str]        # the photos with a pose, sorted
    c2w: np.ndarray              # (R, 4, 4) of `registered`, OpenGL axes, COLMAP's world
    camera: dict                 # transforms.json camera keys (camera_model, fl_x, ..., k1, k2, p1, p2)
    points: np.ndarray           # (P, 3) sparse points, COLMAP's world
    colours: np.ndarray          # (P, 3) uint8
    observations: list = field(default_factory=list)  # per registered photo: (point index (k,), xy (k, 2))
    reprojection_error: float = 0.0  # mean, px
    seconds: dict = field(default_factory=dict)

    @property
    def unregistered(self) -> list[str]:
        kept = set(self.registered)
        return [n for n in self.names if n not in kept]


def photo_files(folder: Path) -> tuple[Path, list[str]]:
    """The photos of a capture folder: its ``images/`` subfolder when it has one, else the folder
    itself (a ``masks/`` folder beside them is not photos); (root, names relative to it, sorted)."""
    folder = Path(folder)
    if not folder.is_dir():
        raise InputError(f"{folder}: capture folder not found (capture.folder)")
    root = folder / "images" if (folder / "images").is_dir() else folder
    names = sorted(str(p.relative_to(root)) for p in root.rglob("*")
                   if p.is_file() and p.suffix.lower() in IMAGE_SUFFIXES and "masks" not in p.relative_to(root).parts)
    return root, names


def check_photos(root: Path, names: list[str], min_registered: int) -> tuple[int, int]:
    """The photos' common (width, height); InputError when there are too few to register
    `min_registered`, when one is unreadable, or when they come in more than one size."""
    from drwlc.core.io import read_rgba

    if len(names) < max(MIN_PHOTOS, min_registered):
        raise InputError(f"{root}: {len(names)} photos; structure from motion needs at least "
                         f"{max(MIN_PHOTOS, min_registered)} that register (capture.sfm.min_registered): take 40 to 80 "
                         "photos around the object, each overlapping the one before")
    sizes: dict[tuple[int, int], list[str]] = {}
    for name in names:
        rgb, _ = read_rgba(root / name)
        sizes.setdefault((rgb.shape[1], rgb.shape[0]), []).append(name)
    if len(sizes) > 1:
        parts = ", ".join(f"{w}x{h}: {len(v)} (e.g. {v[0]})" for (w, h), v in sorted(sizes.items()))
        raise InputError(f"{root}: photos of {len(sizes)} sizes ({parts}); the capture is solved for one camera: "
                         "use the photos of one camera at one size (or resize them all alike)")
    return next(iter(sizes))


def camera_keys(model: str, params, width: int, height: int) -> dict:
    """nerfstudio's transforms.json camera keys of a COLMAP camera (no fisheye models)."""
    p = [float(v) for v in params]
    if model == "SIMPLE_PINHOLE":
        fx = fy = p[0]
        cx, cy, dist = p[1], p[2], [0.0] * 4
    elif model == "PINHOLE":
        fx, fy, cx, cy, dist = p[0], p[1], p[2], p[3], [0.0] * 4
    elif model == "SIMPLE_RADIAL":
        fx = fy = p[0]
        cx, cy, dist = p[1], p[2], [p[3], 0.0, 0.0, 0.0]
    elif model == "RADIAL":
        fx = fy = p[0]
        cx, cy, dist = p[1], p[2], [p[3], p[4], 0.0, 0.0]
    elif model == "OPENCV":
        fx, fy, cx, cy, dist = p[0], p[1], p[2], p[3], p[4:8]
    else:
        raise InputError(f"capture.sfm.camera_model {model}: not a pinhole camera model")
    return {"camera_model": "OPENCV", "fl_x": fx, "fl_y": fy, "cx": cx, "cy": cy, "w": int(width), "h": int(height),
            "k1": dist[0], "k2": dist[1], "p1": dist[2], "p2": dist[3]}


def _c2w(image) -> np.ndarray:
    cam_from_world = image.cam_from_world()
    r, t = cam_from_world.rotation.matrix(), np.asarray(cam_from_world.translation)
    c2w = np.eye(4)
    c2w[:3, :3] = r.T @ GL_TO_CV  # COLMAP's camera axes are OpenCV's
    c2w[:3, 3] = -r.T @ t
    return c2w


def run_sfm(folder: Path, cfg, progress: bool = True, threads: int = 1) -> SfmResult:
    """Structure from motion of the photos in `folder` (`photo_files`) with `cfg`
    (`drwlc.capture.config.SfmConfig`) on `threads` CPU threads (the machine's workers); see the module
    docstring."""
    import pycolmap

    pycolmap.logging.minloglevel = 2  # COLMAP's INFO lines would bury the stage's own
    root, names = photo_files(folder)
    width, height = check_photos(root, names, cfg.min_registered)
    seconds = {}
    with tempfile.TemporaryDirectory(prefix="drwlc-sfm-") as tmp:
        db = Path(tmp) / "database.db"
        pycolmap.set_random_seed(int(cfg.seed))
        reader = pycolmap.ImageReaderOptions()
        reader.camera_model = cfg.camera_model
        extraction = pycolmap.FeatureExtractionOptions()
        extraction.num_threads = threads
        extraction.max_image_size = cfg.max_image_size
        extraction.sift.max_num_features = cfg.max_features
        start = time.perf_counter()
        print(f"sfm: {len(names)} photos of {width}x{height} in {root}: features, matches, mapping "
              f"({cfg.camera_model} camera)")
        pycolmap.extract_features(db, root, image_names=names, camera_mode=pycolmap.CameraMode.SINGLE,
                                  reader_options=reader, extraction_options=extraction, device=pycolmap.Device.cpu)
        seconds["features"] = time.perf_counter() - start
        matching = pycolmap.FeatureMatchingOptions()
        matching.num_threads = threads
        start = time.perf_counter()
        pycolmap.match_exhaustive(db, matching_options=matching, device=pycolmap.Device.cpu)
        seconds["matches"] = time.perf_counter() - start
        options = pycolmap.IncrementalPipelineOptions()
        options.num_threads = threads
        options.random_seed = int(cfg.seed)
        options.min_model_size = MIN_GROUP
        bar = tqdm(total=len(names), desc="sfm: register photos", unit="photo", disable=not progress)
        start = time.perf_counter()
        models = pycolmap.incremental_mapping(db, root, Path(tmp) / "sparse", options=options,
                                              initial_image_pair_callback=lambda: bar.update(2),
                                              next_image_callback=lambda: bar.update(1))
        bar.close()
        seconds["mapping"] = time.perf_counter() - start
    groups = sorted(models.values(), key=lambda m: -m.num_reg_images())
    if not groups:
        raise InputError(f"{root}: no two photos could be matched: give the scene texture (a patterned cloth or "
                         "newspaper under the object) and take photos that overlap more")
    if len(groups) > 1 and groups[1].num_reg_images() >= MIN_GROUP:
        sizes = " and ".join(str(g.num_reg_images()) for g in groups)
        examples = ", ".join(sorted(im.name for im in g.images.values())[0] for g in groups[:2])
        raise InputError(f"{root}: the photos register in {len(groups)} disconnected groups ({sizes} photos, e.g. "
                         f"{examples}); take photos between them so each overlaps its neighbours")
    model = groups[0]
    registered = sorted(im.name for im in model.images.values() if im.has_pose)
    if len(registered) < cfg.min_registered:
        raise InputError(f"{root}: {len(registered)} of {len(names)} photos registered, fewer than "
                         f"{cfg.min_registered} (capture.sfm.min_registered): take more photos that overlap, with "
                         "texture in the scene (not a bare table or wall)")
    camera = next(iter(model.cameras.values()))
    ids = list(model.points3D.keys())
    index = {pid: k for k, pid in enumerate(ids)}
    by_name = {im.name: im for im in model.images.values()}
    observations = []
    for name in registered:
        pts, xy = [], []
        for p2 in by_name[name].points2D:
            if p2.has_point3D():
                pts.append(index[p2.point3D_id])
                xy.append(p2.xy)
        observations.append((np.asarray(pts, dtype=np.int64), np.asarray(xy, dtype=np.float64).reshape(-1, 2)))
    return SfmResult(folder=root, names=names, registered=registered,
                     c2w=np.stack([_c2w(by_name[n]) for n in registered]),
                     camera=camera_keys(cfg.camera_model, camera.params, camera.width, camera.height),
                     points=np.array([model.points3D[i].xyz for i in ids], dtype=np.float64).reshape(-1, 3),
                     colours=np.array([model.points3D[i].color for i in ids], dtype=np.uint8).reshape(-1, 3),
                     observations=observations, reprojection_error=float(model.compute_mean_reprojection_error()),
                     seconds=seconds)
