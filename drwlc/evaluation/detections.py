"""The detect stage's output: every model's detections of every evaluation set, as saved.

``<root>/<model>/<set>.json`` is that model's COCO results on that set (a list of {image_id,
category_id, bbox, score, theta, phi, gamma}, `drwlc.detr.inference`), the set's own
image ids. The seconds each took are a report of their own ({model: {set: seconds}}): a time in
the cached detections would make every re-run of the detection new to the stages after it.
JSON writes a Python float's shortest repr, so every float reads back the same.
"""

from __future__ import annotations

import json
from pathlib import Path

from drwlc.core.errors import InputError
from drwlc.core.io import atomic_dir, read_json, write_json


def detections_path(root, model: str, set_name: str) -> Path:
    return Path(root) / model / f"{set_name}.json"


def write_detections(root, times, found: dict) -> None:
    """`found` {(model, set): (results, seconds)}: the results under `root`, the seconds to `times`."""
    seconds: dict = {}
    with atomic_dir(root) as tmp:  # a failed run leaves no half-written folder
        for (model, set_name), (results, took) in found.items():
            path = detections_path(tmp, model, set_name)
            path.parent.mkdir(parents=True, exist_ok=True)
            path.write_text(json.dumps(results))
            seconds.setdefault(model, {})[set_name] = took
    write_json(times, seconds)


def read_detections(root, model: str, set_name: str) -> list[dict]:
    """The results of `model` on `set_name`; InputError when the detect stage made none."""
    path = detections_path(root, model, set_name)
    if not path.is_file():
        raise InputError(f"{path}: no detections of the {model} model on {set_name} (run the detect stage)")
    return read_json(path, "detections")


def read_times(times) -> dict:
    """{model: {set: seconds}} of the detect stage's times file."""
    return read_json(times, "detection times", "run the detect stage")
