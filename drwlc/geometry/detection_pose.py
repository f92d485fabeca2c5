"""What a detection's pose means in a camera: gamma scaled from the model's training camera,
and (R, t) at the box centre.

A detection's 6-DoF pose without refinement (`detection_Rt`) is
``pose_to_Rt(theta, phi, gamma, 0, u, v, intrinsics)`` at the box centre (u, v), with gamma
first scaled from the model's training camera to this one (`gamma_scale`).
"""

from __future__ import annotations

import math

import numpy as np

from drwlc.geometry.intrinsics import Intrinsics, intrinsics_from_opencv
from drwlc.geometry.pose6d import pose_to_Rt


def model_camera(model, width: int, height: int) -> Intrinsics | None:
    """The camera a model's gamma refers to for a width x height image: its training field of
    view across the image's longer side, square pixels, the principal point at the centre
    (None when the model does not know its training camera)."""
    fov = getattr(model, "fov_deg", None)
    if fov is None:
        return None
    f = 0.5 * max(width, height) / math.tan(math.radians(fov) / 2)
    return Intrinsics(int(width), int(height), f, f, width / 2.0, height / 2.0)


def gamma_scale(model, intr: Intrinsics | None) -> float:
    """Factor from the model's gamma (its training camera, `model_camera`) to a camera `intr`.

    The model reads distance from apparent size, so the distance scales with the focal length:
    sqrt(fx fy) / f_model (1 when either camera is unknown).
    """
    ref = model_camera(model, intr.width, intr.height) if intr is not None else None
    if ref is None:
        return 1.0
    return math.sqrt(intr.fx * intr.fy) / ref.fx


def detection_Rt(det: dict, intr: Intrinsics) -> tuple[np.ndarray, np.ndarray]:
    """(R (3, 3), t (3,)) of a COCO result whose gamma is already in `intr`'s camera: the
    viewpoint seen along the ray through the box centre, no roll."""
    x, y, w, h = (float(v) for v in det["bbox"])
    r, t = pose_to_Rt(float(det["theta"]), float(det["phi"]), float(det["gamma"]), 0.0, x + w / 2.0, y + h / 2.0,
                      intr)
    return r, t


def add_Rt(det: dict, intr: Intrinsics) -> dict:
    """`det` with ``R`` (9 numbers, row by row) and ``t`` (3, scene units) of `detection_Rt`."""
    r, t = detection_Rt(det, intr)
    det["R"] = [float(v) for v in r.reshape(-1)]
    det["t"] = [float(v) for v in t]
    return det


def labels_intrinsics(labels: dict) -> dict:
    """{image_id: Intrinsics} of a COCO labels dict whose images carry ``K`` (OpenCV, as the
    testsets stage writes them); images without K are left out."""
    return {int(im["id"]): intrinsics_from_opencv(im["K"], im["width"], im["height"])
            for im in labels["images"] if "K" in im}


def with_Rt(results: list[dict], intrinsics: dict, model=None) -> list[dict]:
    """Copies of COCO results with ``R`` and ``t`` in the camera of each one's image
    (`intrinsics`: {image_id: Intrinsics}), gamma first scaled from `model`'s training camera to
    that camera (`gamma_scale`; no scaling without a model). For evaluate: ``with_Rt(results,
    labels_intrinsics(labels), model)``, then `drwlc.evaluation.metrics.score` with the model points."""
    out = []
    for det in results:
        intr = intrinsics[int(det["image_id"])]
        d = dict(det)
        d["gamma"] = float(d["gamma"]) * (gamma_scale(model, intr) if model is not None else 1.0)
        out.append(add_Rt(d, intr))
    return out
