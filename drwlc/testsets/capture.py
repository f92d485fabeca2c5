"""Test sets from a real capture's held-out frames (`capture.heldout_share`, `drwlc.capture.folder.import_capture`).

The held-out frames are real images with known poses and masks that nerf_fit, watch and learn
never saw, so they are exact ground truth for the user's own object:

* ``capture_heldout``: each frame as photographed (its own backdrop), seen by the rig's camera;
  the box is the mask's, the pose the frame's (theta, phi, gamma and R, t);
* ``capture_composite``: the masked object of each frame composited onto photographs of the
  evaluation part of the split (`drwlc.testsets.photos.PHOTOS`, evaluation only), with the evaluation
  camera effects, a few backgrounds a frame.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from drwlc.core.io import read_gray, read_rgb, write_png
from drwlc.core.seeds import STREAM_TEST_CAPTURE, rng_for
from drwlc.formats.coco import CocoBuilder
from drwlc.formats.transforms_json import read_transforms
from drwlc.geometry.boxes import mask_to_box
from drwlc.geometry.intrinsics import Intrinsics
from drwlc.geometry.pose6d import c2w_to_Rt
from drwlc.geometry.viewpoint import c2w_to_viewpoint
from drwlc.sim.effects import EvalCameraEffects

CAPTURE_SETS = ("capture_heldout", "capture_composite")


def heldout_capture(heldout: Path) -> bool:
    """True when `heldout` holds real capture frames (not the simulator's held-out renders)."""
    import json

    path = Path(heldout) / "transforms.json"
    return path.is_file() and json.loads(path.read_text()).get("source") == "capture"


def _frames(heldout: Path):
    """(frame, photographed rgb, alpha float, mask bool, K) of every held-out frame."""
    transforms = read_transforms(heldout / "transforms.json")
    for frame in transforms.frames:
        name = Path(frame.file_path).name
        alpha = read_gray(heldout / "alpha" / name, "mask").astype(np.float32) / 255.0
        rgb = read_rgb(heldout / "photos" / name)
        intr = Intrinsics.from_fov((rgb.shape[1], rgb.shape[0]), np.degrees(transforms.camera_angle_x))
        yield frame, rgb, alpha, alpha >= 0.5, intr.opencv_matrix().tolist()


def _annotate(coco: CocoBuilder, name: str, mask_name: str, frame, mask: np.ndarray, k: list) -> None:
    r, t = c2w_to_Rt(frame.c2w)
    theta, phi, gamma = (float(v) for v in c2w_to_viewpoint(frame.c2w))
    image_id = coco.add_image(name, mask.shape[1], mask.shape[0], mask_file=mask_name, K=k)
    coco.add_annotation(image_id, mask_to_box(mask), theta, phi, gamma, visible_fraction=1.0,
                        R=[float(v) for v in r.reshape(-1)], t=[float(v) for v in t.reshape(-1)])


def make_capture_sets(heldout: Path, out: Path, composites_per_frame: int = 3, seed: int = 1000) -> list[str]:
    """`capture_heldout` and `capture_composite` under `out` from the held-out frames in
    `heldout`; returns the names written (none when no frame was held out)."""
    from drwlc.sim.assets import package_photo
    from drwlc.testsets.photos import PHOTOS, random_crop

    heldout, out = Path(heldout), Path(out)
    if not heldout_capture(heldout):
        return []
    rng = rng_for(seed, STREAM_TEST_CAPTURE)
    photos = [package_photo(name) for name in PHOTOS]
    effects = EvalCameraEffects()
    own = CocoBuilder(info={"description": "drwlc capture_heldout: real held-out capture frames, exact ground truth"})
    comp = CocoBuilder(info={"description": "drwlc capture_composite: held-out capture frames' objects on "
                                            "scikit-image's photographs (evaluation only)"})
    i = 0
    for j, (frame, rgb, alpha, mask, k) in enumerate(_frames(heldout)):
        if mask_to_box(mask) is None:
            continue
        name, mask_name = f"images/{j:05d}.png", f"masks/{j:05d}.png"
        write_png(out / "capture_heldout" / name, rgb)
        write_png(out / "capture_heldout" / mask_name, mask.astype(np.uint8) * 255)
        _annotate(own, name, mask_name, frame, mask, k)
        for _ in range(composites_per_frame):
            background = random_crop(photos[int(rng.integers(len(photos)))], max(rgb.shape[:2]), rng)
            background = background[:rgb.shape[0], :rgb.shape[1]].astype(np.float32)
            image = rgb.astype(np.float32) * alpha[..., None] + background * (1.0 - alpha[..., None])
            name, mask_name = f"images/{i:05d}.png", f"masks/{i:05d}.png"
            write_png(out / "capture_composite" / name,
                      effects.apply(np.clip(np.round(image), 0, 255).astype(np.uint8), rng))
            write_png(out / "capture_composite" / mask_name, mask.astype(np.uint8) * 255)
            _annotate(comp, name, mask_name, frame, mask, k)
            i += 1
    own.write(out / "capture_heldout" / "annotations.json")
    comp.write(out / "capture_composite" / "annotations.json")
    return list(CAPTURE_SETS)
