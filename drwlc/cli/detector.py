"""`drwlc.Detector`: a trained model, its camera and optionally a NerfTree, as one object to call.

    from drwlc import Detector

    detector = Detector("data/check/model.pt", fov_deg=60.0)      # or camera="camera.json"
    for det in detector.detect("photo.jpg"):                        # a path or an RGB uint8 array
        print(det.box, det.score, det.viewpoint, det.R, det.t)

With ``nerf="data/nerf", refine=True`` each image's best detection is refined by
render-and-compare through the NerfTree (`drwlc.refine`). `drwlc detect` is this class over
files; a `Detection`'s `result` is the COCO result entry it writes.

A camera with lens distortion (OpenCV's k1, k2, p1, p2, k3 in the camera file) has each image
undistorted first, into the pinhole camera of the same fx, fy, cx, cy
(`drwlc.geometry.intrinsics.remap_to_camera`, as the capture importer does): boxes, R and t are
then in that undistorted image (`undistort` gives it), and each result says ``undistorted``.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from drwlc.core.errors import InputError
from drwlc.detr.inference import DEFAULT_TOP_K
from drwlc.detr.multiscale import MultiScaleConfig
from drwlc.geometry.intrinsics import FrameCamera, Intrinsics

DEFAULT_MODEL = "data/check/model.pt"
MIN_IMAGE_SIDE = 16          # px: a smaller image holds no object to find
MAX_IMAGE_PIXELS = 64 * 10**6  # a larger one is refused before it is decoded (a 20000 x 20000 PNG is 1.2 GB)


def check_image_size(width: int, height: int, where: str) -> None:
    """InputError naming `where` unless a width x height image is one detection can search."""
    if min(width, height) < MIN_IMAGE_SIDE:
        raise InputError(f"{where}: image is {width}x{height} px, too small to search (at least {MIN_IMAGE_SIDE} px "
                         "a side)")
    if width * height > MAX_IMAGE_PIXELS:
        raise InputError(f"{where}: image is {width}x{height} px ({width * height / 1e6:.0f} MP), more than the "
                         f"{MAX_IMAGE_PIXELS // 10**6} MP detection reads; downscale it")


def read_image(path: str | os.PathLike) -> np.ndarray:
    """An image file as RGB uint8, its size checked from its header before it is decoded
    (`check_image_size`); InputError naming the file when it is missing, unreadable or refused."""
    from PIL import Image, UnidentifiedImageError

    from drwlc.core.io import read_rgb

    path = Path(path)
    if not path.is_file():
        raise InputError(f"{path}: image not found")
    limit, Image.MAX_IMAGE_PIXELS = Image.MAX_IMAGE_PIXELS, None  # the header only: our own limit below
    try:
        with Image.open(path) as im:
            width, height = im.size
    except (UnidentifiedImageError, OSError, ValueError):
        raise InputError(f"{path}: not a readable image") from None
    finally:
        Image.MAX_IMAGE_PIXELS = limit
    check_image_size(width, height, str(path))
    return read_rgb(path)


@dataclass
class Detection:
    """One detection: its box [x, y, w, h] in the image's pixels, score, viewpoint (theta, phi in
    degrees, gamma in scene units), and the object-to-camera pose R (3, 3) and t (3,) in the OpenCV
    camera (None when the camera is unknown); `result` is the COCO result entry."""

    box: list[float]
    score: float
    theta: float
    phi: float
    gamma: float
    R: np.ndarray | None
    t: np.ndarray | None
    refined: bool | None
    result: dict

    @property
    def viewpoint(self) -> tuple[float, float, float]:
        return self.theta, self.phi, self.gamma

    @classmethod
    def from_result(cls, result: dict) -> "Detection":
        return cls([float(v) for v in result["bbox"]], float(result["score"]), float(result["theta"]),
                   float(result["phi"]), float(result["gamma"]),
                   np.reshape(result["R"], (3, 3)) if "R" in result else None,
                   np.asarray(result["t"], dtype=np.float64) if "t" in result else None,
                   result.get("refined"), result)


def load_model(model: str | os.PathLike | None = None, onnx: str | os.PathLike | None = None):
    """The torch model of a checkpoint (default data/check/model.pt) or the onnxruntime one of an
    exported file (`drwlc export`); InputError when the file is missing."""
    if onnx is not None:
        from drwlc.detr.onnx import load_onnx

        return load_onnx(onnx)
    from drwlc.detr.inference import load_model as load_checkpoint

    path = model or DEFAULT_MODEL
    if not Path(path).is_file():
        raise InputError(f"{path}: model checkpoint not found")
    return load_checkpoint(path)


class Detector:
    """A model that finds the object and its pose in images of any size (module docstring).

    The camera of an image is `camera` (a camera file, `drwlc.formats.camera_file`, an
    `Intrinsics` or a `FrameCamera` with distortion; it must fit the image), a horizontal field of
    view `fov_deg`, or else the model's training camera across the image's longer side. `nerf`
    (the nerf_fit folder) is needed for `refine` and for `inset`; `crop_pose` (the crop_pose
    stage's model.pt) adds each detection's PnP pose (``crop_R``, ``crop_t``), or with `refine`
    starts from it. `detection` says how an image of any size is searched (the whole image and
    finer tiles, `drwlc.detr.multiscale`)."""

    def __init__(self, model: str | os.PathLike | None = None, *, onnx: str | os.PathLike | None = None,
                 camera: str | os.PathLike | Intrinsics | None = None, fov_deg: float | None = None,
                 nerf: str | os.PathLike | None = None, refine: bool = False, score_threshold: float = 0.5,
                 top_k: int = DEFAULT_TOP_K, detection: MultiScaleConfig = MultiScaleConfig(),
                 crop_pose: str | os.PathLike | None = None):
        if camera is not None and fov_deg is not None:
            raise InputError("Detector: camera and fov_deg both give the camera: use one")
        if refine and nerf is None:
            raise InputError("Detector: refine needs nerf, the fitted NeRF folder the model was trained from")
        if isinstance(camera, (str, os.PathLike)):
            from drwlc.formats.camera_file import read_frame_camera

            camera = read_frame_camera(camera)
        # The lens, when it distorts: images are undistorted into `camera`, its pinhole intrinsics.
        self.lens = camera if isinstance(camera, FrameCamera) and camera.distortion is not None else None
        self.camera = camera.intrinsics if isinstance(camera, FrameCamera) else camera
        self.fov_deg = fov_deg
        self.model = load_model(model, onnx)
        self.score_threshold, self.top_k, self.detection = score_threshold, top_k, detection
        self.renderer = self.refiner = self.crop_pose = None
        if crop_pose is not None:
            from drwlc.croppose.pnp import CropPoseEstimator

            self.crop_pose = CropPoseEstimator.load(crop_pose)
        if nerf is not None:
            from drwlc.nerf import load_renderer

            self.renderer = load_renderer(nerf)
        if refine:
            from drwlc.refine import RefineConfig, Refiner, check_nerf

            check_nerf(self.model, nerf)
            self.refiner = Refiner(self.renderer, RefineConfig(), self.crop_pose)

    @property
    def knows_camera(self) -> bool:
        """Whether every image gets a camera (given, or the model's training camera)."""
        return self.camera is not None or self.fov_deg is not None or getattr(self.model, "fov_deg", None) is not None

    def camera_for(self, width: int, height: int, where: str = "camera") -> Intrinsics | None:
        """The intrinsics of a `width` x `height` image (class docstring), None when unknown."""
        from drwlc.geometry.detection_pose import model_camera

        if self.camera is not None:
            self.camera.check_image(width, height, where)
            return self.camera
        if self.fov_deg is not None:
            return Intrinsics.from_fov((width, height), self.fov_deg)
        return model_camera(self.model, width, height)

    def undistort(self, rgb: np.ndarray, where: str = "camera") -> np.ndarray:
        """The image (RGB uint8 (H, W, 3)) as the detector sees it: undistorted into the pinhole
        camera when the camera has lens distortion (white where the lens saw nothing), else as given."""
        if self.lens is None:
            return rgb
        from drwlc.geometry.intrinsics import remap_to_camera

        self.camera.check_image(rgb.shape[1], rgb.shape[0], where)
        out = remap_to_camera(np.asarray(rgb, dtype=np.float32), self.lens, self.camera, border=255.0)
        return np.clip(np.round(out), 0, 255).astype(np.uint8)

    def results(self, rgb: np.ndarray, image_id: int = 1, where: str = "camera", undistorted: bool = False
                ) -> list[dict]:
        """COCO results of one RGB uint8 image (H, W, 3), best first: box, score, viewpoint with gamma
        in this image's camera, R and t when the camera is known, and the
        refined pose of the best one with `refine`. An image of a camera with distortion is
        undistorted first (`undistort`; `undistorted`: the caller did it already)."""
        from drwlc.detr.multiscale import detect
        from drwlc.geometry.detection_pose import add_Rt, gamma_scale

        check_image_size(rgb.shape[1], rgb.shape[0], "image")
        intr = self.camera_for(rgb.shape[1], rgb.shape[0], where)
        if self.lens is not None and not undistorted:
            rgb = self.undistort(rgb, where)
        dets = detect(self.model, rgb, self.detection, self.score_threshold, self.top_k, image_id)
        scale = gamma_scale(self.model, intr)
        for d in dets:
            d["gamma"] *= scale
            if intr is not None:
                add_Rt(d, intr)
            if self.lens is not None:
                d["undistorted"] = True
        if self.refiner is not None and dets:
            if intr is None:
                raise InputError("refine: the model does not know its training camera; give a camera or fov_deg")
            dets = self.refiner.refine_image_results(rgb, dets, intr) + dets[1:]
        elif self.crop_pose is not None and intr is not None:
            for d in dets:
                found = self.crop_pose.pose(rgb, d["bbox"], intr)
                if found is not None:
                    d.update(crop_R=found.r.reshape(-1).tolist(), crop_t=found.t.tolist(), crop_inliers=found.inliers)
        return dets[:self.top_k]

    def detect(self, image: str | os.PathLike | np.ndarray) -> list[Detection]:
        """The detections of one image (a file, or an RGB uint8 array (H, W, 3)), best first."""
        if isinstance(image, (str, os.PathLike)):
            image = read_image(image)
        return [Detection.from_result(r) for r in self.results(np.asarray(image))]

    def inset(self, result: dict, width: int, height: int) -> np.ndarray | None:
        """The NerfTree's render at a result's viewpoint, seen by the model's own camera (its gamma
        before this image's camera scaled it), uint8 RGB, for overlays; None without `nerf`."""
        if self.renderer is None:
            return None
        from drwlc.evaluation.overlay import pose_inset
        from drwlc.geometry.detection_pose import gamma_scale

        scale = gamma_scale(self.model, self.camera_for(width, height))
        own = {**result, "gamma": float(result["gamma"]) / scale}
        return pose_inset(self.renderer, own, getattr(self.model, "fov_deg", None) or 40.0)
