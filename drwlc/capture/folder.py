"""A user's capture folder imported into the rig layout.

`import_capture` validates a user's folder (nerfstudio / instant-ngp transforms.json, images of
any size and camera, masks in the alpha channel or ``masks/``) and writes it into the same
``<rig>`` layout as the simulated rig: the masked object on the white backdrop, in the rig's
render camera; a share of the frames is held out as exact ground truth for evaluation.
"""

from __future__ import annotations

import math
import tempfile
from pathlib import Path

import numpy as np
from tqdm import tqdm

from drwlc.capture.orient import Similarity, aimed, orientation
from drwlc.core.errors import InputError
from drwlc.core.io import atomic_dir, read_rgba, write_png
from drwlc.formats.transforms_json import Frame, Transforms, read_capture_transforms, write_transforms
from drwlc.geometry.intrinsics import Intrinsics
from drwlc.geometry.viewpoint import common_centre

MASK_SUFFIXES = (".png", ".jpg", ".jpeg", ".bmp", ".webp", ".tif", ".tiff")


def frame_mask_path(folder: Path, frame_doc: dict, file_path: str) -> Path | None:
    """Where a frame's object mask is: its ``mask_path`` (nerfstudio), else a file of the
    image's name (any image suffix) in ``<folder>/masks/``, else None (the alpha channel, if any)."""
    if frame_doc.get("mask_path"):
        return folder / str(frame_doc["mask_path"])
    stem = Path(file_path).stem
    for suffix in MASK_SUFFIXES:
        candidate = folder / "masks" / f"{stem}{suffix}"
        if candidate.is_file():
            return candidate
    return None


def frame_alpha(folder: Path, frame_doc: dict, file_path: str, rgba_alpha) -> tuple[np.ndarray | None, str]:
    """A frame's object mask as float32 (H, W) in [0, 1] and where it came from ("masks",
    "alpha" or "none"): a mask file wins over the image's alpha channel."""
    from drwlc.core.io import read_gray

    path = frame_mask_path(folder, frame_doc, file_path)
    if path is not None:
        return read_gray(path, "mask").astype(np.float32) / 255.0, "masks"
    if rgba_alpha is not None:
        return rgba_alpha.astype(np.float32) / 255.0, "alpha"
    return None, "none"


def on_white(rgb: np.ndarray, alpha: np.ndarray | None, source, target, where: str) -> np.ndarray:
    """A frame (uint8 RGB, object mask `alpha` or None) seen by the rig's `target` camera, the
    object on the white backdrop (`resampled_frame`)."""
    return resampled_frame(rgb, alpha, source, target, where)[0]


def resampled_frame(rgb: np.ndarray, alpha: np.ndarray | None, source, target, where: str, rotation=None):
    """A frame as the rig's `target` camera sees it (turned by `rotation`, source to target camera
    axes, when the rig camera is aimed elsewhere: `drwlc.capture.orient.aimed`): (on white uint8,
    alpha float32 (H, W) or None, as photographed uint8). On white: premultiplied, so no backdrop
    colour bleeds into the edge; where the target sees past the image the backdrop is white, true
    only when the object lies wholly inside the image, so a mask touching the border there is refused."""
    from drwlc.geometry.intrinsics import reaches_outside, remap_to_camera

    photographed = to_uint8(remap_to_camera(rgb.astype(np.float32), source, target, border=255.0, rotation=rotation))
    if alpha is None:  # no mask: the capture's backdrop is white already
        return photographed, None, photographed
    if reaches_outside(source, target, rotation) and _touches_border(alpha):
        widest = source.widest_square_fov() if rotation is None else _widest_fov(source, target, rotation)
        raise InputError(f"{where}: the object touches the image border and the rig's view reaches past it; "
                         f"lower capture.fov_deg to at most {widest:.1f}")
    a = remap_to_camera(alpha, source, target, border=0.0, rotation=rotation)
    premultiplied = remap_to_camera(rgb.astype(np.float32) * alpha[..., None], source, target, border=0.0,
                                    rotation=rotation)
    return to_uint8(premultiplied + 255.0 * (1.0 - a[..., None])), a, photographed


def _widest_fov(source, target, rotation) -> float:
    """The widest field of view (degrees, to 0.1) of the rig's camera, turned by `rotation`, that
    stays inside the `source` image (bisection on `reaches_outside`)."""
    from drwlc.geometry.intrinsics import reaches_outside

    lo, hi = 0.0, 2.0 * math.degrees(math.atan(target.width / (2.0 * target.fx)))
    while hi - lo > 0.05:
        mid = 0.5 * (lo + hi)
        inside = not reaches_outside(source, Intrinsics.from_fov(target.width, mid), rotation)
        lo, hi = (mid, hi) if inside else (lo, mid)
    return lo


MIN_FRAMES_TO_HOLD_OUT = 20  # fewer frames than this and none can be spared for evaluation
POSE_DECIMALS = 10           # oriented poses are written rounded: a capture rotated and scaled gives the same bytes
WHITE_DISTANCE = 0.08        # a mask-less capture: colour distance from white that counts as the object


def heldout_frames(c2ws: np.ndarray, share: float) -> list[int]:
    """Indices of `share` of the frames, spread over the viewing sphere: farthest-point sampling
    of the cameras' directions from the centre, from the frame nearest the mean direction (so the
    choice depends on the poses alone, not on the frames' order beyond ties)."""
    n = int(round(share * len(c2ws)))
    if n == 0:
        return []
    dirs = c2ws[:, :3, 3] / np.linalg.norm(c2ws[:, :3, 3], axis=1, keepdims=True).clip(min=1e-12)
    mean = dirs.mean(0)
    chosen = [int(np.argmax(dirs @ (mean / max(np.linalg.norm(mean), 1e-12))))]
    nearest = 1.0 - dirs @ dirs[chosen[0]]
    while len(chosen) < n:
        nxt = int(np.argmax(nearest))
        chosen.append(nxt)
        nearest = np.minimum(nearest, 1.0 - dirs @ dirs[nxt])
    return sorted(chosen)


def _touches_border(alpha: np.ndarray, level: float = 0.5) -> bool:
    return bool((alpha[0] > level).any() or (alpha[-1] > level).any() or (alpha[:, 0] > level).any()
                or (alpha[:, -1] > level).any())


def to_uint8(image: np.ndarray) -> np.ndarray:
    return np.clip(np.round(image), 0, 255).astype(np.uint8)


def capture_similarity(c2ws: np.ndarray, orient: str, scale, radius: float, where: str) -> tuple[Similarity, dict]:
    """The similarity into the rig frame of a capture's cameras: `drwlc.capture.orient.orientation`
    (orient "auto"), or (orient "given") the capture's own axes and units, the origin moved to the
    point the cameras look at."""
    if orient == "auto":
        return orientation(c2ws, scale, radius, where)
    centre, _ = common_centre(c2ws)
    return Similarity(np.eye(3), centre, 1.0), {"up_from": "given"}


def import_capture(folder: Path, rig_dir: Path, size: int = 128, fov_deg: float = 40.0,
                   heldout_dir: Path | None = None, heldout_share: float = 0.0, orient: str = "auto",
                   scale: float | None = None, radius: float = 1.3, source_name: str | None = None,
                   aim: bool | None = None) -> Transforms:
    """A user's capture (nerfstudio / instant-ngp transforms.json and images of any size and
    camera, see `drwlc.formats.transforms_json.frame_camera`; the object's mask in each image's alpha channel or
    in ``masks/``, any backdrop) in the rig layout: every frame resampled into the rig's square
    `size` camera of `fov_deg`, the masked object on the white backdrop, and the poses moved so
    that the point every camera looks at is the origin (the rig centre). Without masks the
    images' backdrop must be white already. The poses are oriented, centred and scaled by
    `capture_similarity` (`orient`, `scale`, `radius`: capture.orient, capture.scale and the rig
    radius); with `aim` (default: when oriented) each rig camera is turned to look at the origin
    (`drwlc.capture.orient.aimed`). `heldout_share` of the frames (`heldout_frames`) go
    to `heldout_dir` instead of the rig, with their masks and the frames as photographed
    (``photos/``): the ground truth of nerf_fit's held-out report and of the `capture_heldout`
    test sets; `source_name` is the capture's name the rig records (default `folder`). Nothing is
    written unless every frame imports."""
    from drwlc.formats.transforms_json import frame_camera

    folder = Path(folder)
    if not folder.is_dir():
        raise InputError(f"{folder}: capture folder not found (capture.folder)")
    tf_path = folder / "transforms.json"
    doc, frames_in = read_capture_transforms(tf_path)
    if heldout_share > 0 and len(frames_in) < MIN_FRAMES_TO_HOLD_OUT:
        raise InputError(f"{tf_path}: {len(frames_in)} frames, too few to hold any out for evaluation (at least "
                         f"{MIN_FRAMES_TO_HOLD_OUT}); add frames or set capture.heldout_share: 0")
    target = Intrinsics.from_fov(size, fov_deg)
    similarity, oriented = capture_similarity(np.stack([f.c2w for f in frames_in]), orient, scale, radius,
                                              str(tf_path))
    c2ws = similarity.c2w(np.stack([f.c2w for f in frames_in]))
    if orient == "auto":
        c2ws = np.round(c2ws, POSE_DECIMALS) + 0.0  # + 0.0: no negative zeros
    held = set(heldout_frames(c2ws, heldout_share) if heldout_dir is not None else [])
    frames, held_frames, sources = [], [], set()
    held_out = atomic_dir(heldout_dir) if heldout_dir is not None else tempfile.TemporaryDirectory()
    with atomic_dir(rig_dir) as tmp, held_out as held_tmp:
        held_tmp = Path(held_tmp)
        for i, (frame, frame_doc) in enumerate(zip(tqdm(frames_in, desc="import capture", unit="image"),
                                                   doc["frames"])):
            where = f"{tf_path}: frames[{i}] ({frame.file_path})"
            rgb, rgba_alpha = read_rgba(folder / frame.file_path)
            alpha, source = frame_alpha(folder, frame_doc, frame.file_path, rgba_alpha)
            if alpha is not None and alpha.shape != rgb.shape[:2]:
                raise InputError(f"{frame_mask_path(folder, frame_doc, frame.file_path) or folder / frame.file_path}: "
                                 f"mask is {alpha.shape[1]}x{alpha.shape[0]}, its image {frame.file_path} is "
                                 f"{rgb.shape[1]}x{rgb.shape[0]}")
            sources.add(source)
            if len(sources) > 1:
                raise InputError(f"{where}: mask from {source}, the frames before from "
                                 f"{sorted(sources - {source})[0]}; "
                                 f"give every frame a mask the same way (alpha channel or masks/) or none")
            camera = frame_camera(doc, frame_doc, rgb.shape[1], rgb.shape[0], where)
            c2w, turn = aimed(c2ws[i]) if (orient == "auto" if aim is None else aim) else (c2ws[i], None)
            if turn is not None:
                c2w = np.round(c2w, POSE_DECIMALS) + 0.0
            white, a, photographed = resampled_frame(rgb, alpha, camera, target, where, turn)
            if i in held:
                name = f"images/{len(held_frames):03d}.png"
                if a is None:  # the backdrop is white: the object is what is not
                    a = (np.abs(white.astype(np.float32) / 255.0 - 1.0).max(-1) > WHITE_DISTANCE).astype(np.float32)
                write_png(held_tmp / name, white)
                write_png(held_tmp / name.replace("images/", "masks/"), to_uint8(255.0 * (a >= 0.5)))
                write_png(held_tmp / name.replace("images/", "photos/"), photographed)
                write_png(held_tmp / name.replace("images/", "alpha/"), to_uint8(255.0 * a))
                held_frames.append(Frame(file_path=name, c2w=c2w))
                continue
            name = f"images/{len(frames):03d}.png"
            write_png(tmp / name, white)
            frames.append(Frame(file_path=name, c2w=c2w))
        rig_radius = float(np.median([f.viewpoint[2] for f in frames]))
        out = Transforms(math.radians(fov_deg), frames)
        write_transforms(tmp / "transforms.json", out,
                         extra={"rig_radius": rig_radius, "source": source_name or str(folder),
                                "masks": sorted(sources)[0],
                                "centre_offset": [float(v) for v in similarity.centre],
                                "orientation": {**similarity.to_dict(), **oriented}, "heldout_frames": sorted(held)})
        if heldout_dir is not None and held_frames:
            write_transforms(held_tmp / "transforms.json", Transforms(math.radians(fov_deg), held_frames),
                             extra={"ground_truth": True, "masks": "masks", "source": "capture",
                                    "capture_frames": sorted(held)})
        elif heldout_dir is not None:
            (held_tmp / "NO_GROUND_TRUTH").write_text(f"real capture from {folder}: no frames held out "
                                                      "(capture.heldout_share: 0)\n")
    return out


def write_no_ground_truth(out_dir: Path, reason: str) -> None:
    """For a real capture: an explicit marker that no exact ground truth exists."""
    with atomic_dir(out_dir) as tmp:
        (tmp / "NO_GROUND_TRUTH").write_text(reason + "\n")
