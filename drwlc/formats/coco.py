"""COCO JSON for labels and predictions, with the viewpoint riding on each annotation.

Labels: {"images", "annotations", "categories"}; each annotation carries `bbox`
[x, y, w, h] in pixels and `theta`, `phi`, `gamma`. Predictions are COCO results:
a list of {image_id, category_id, bbox, score, theta, phi, gamma}.
"""

from __future__ import annotations

import os
from pathlib import Path

from drwlc.core.errors import InputError
from drwlc.core.io import read_json, write_json

DEFAULT_CATEGORIES = [{"id": 1, "name": "object", "supercategory": "object"}]
POSE_KEYS = ("theta", "phi", "gamma")


class CocoBuilder:
    """Accumulates images and annotations and writes one COCO labels file."""

    def __init__(self, categories: list[dict] | None = None, info: dict | None = None):
        self.categories = categories or DEFAULT_CATEGORIES
        self.info = info or {}
        self.images: list[dict] = []
        self.annotations: list[dict] = []

    def add_image(self, file_name: str, width: int, height: int, **extra) -> int:
        image_id = len(self.images) + 1
        self.images.append({"id": image_id, "file_name": file_name, "width": int(width),
                            "height": int(height), **extra})
        return image_id

    def add_annotation(self, image_id: int, bbox, theta: float, phi: float, gamma: float,
                       category_id: int = 1, **extra) -> int:
        ann_id = len(self.annotations) + 1
        x, y, w, h = (float(v) for v in bbox)
        self.annotations.append({
            "id": ann_id, "image_id": image_id, "category_id": category_id,
            "bbox": [x, y, w, h], "area": w * h, "iscrowd": 0,
            "theta": float(theta), "phi": float(phi), "gamma": float(gamma), **extra})
        return ann_id

    def to_dict(self) -> dict:
        return {"info": self.info, "images": self.images, "annotations": self.annotations,
                "categories": self.categories}

    def write(self, path: str | os.PathLike) -> None:
        write_json(path, self.to_dict())


def read_labels(path: str | os.PathLike, require_pose: bool = True) -> dict:
    """Read a COCO labels file and check the fields drwlc relies on (the viewpoint too unless
    not `require_pose`: a user's own test images may carry boxes alone)."""
    path = Path(path)
    doc = read_json(path, "COCO labels file")
    if not isinstance(doc, dict):
        raise InputError(f"{path}: expected a COCO object with images, annotations and categories")
    for key in ("images", "annotations", "categories"):
        if not isinstance(doc.get(key), list):
            raise InputError(f"{path}: missing list field {key!r}")
    for ann in doc["annotations"]:
        missing = [k for k in ("image_id", "bbox", *(POSE_KEYS if require_pose else ())) if k not in ann]
        if missing:
            raise InputError(f"{path}: annotation {ann.get('id')} lacks {', '.join(missing)}")
    return doc
