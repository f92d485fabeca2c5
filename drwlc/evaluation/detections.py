"""The detect stage's output: every model's detections of every evaluation set, as saved.

``<root>/<model>/<set>.json`` is that model's COCO results on that set (a list of {image_id,
category_id, bbox, score, theta, phi, gamma, hypotheses}, `drwlc.detr.inference`), the set's own
image ids; ``<root>/times.json`` the seconds each took, {model: {set: seconds}} (throughput is
not a result). JSON writes a Python float's shortest repr, so every float reads back the same.
"""

from __future__ import annotations

import json
from pathlib import Path

from drwlc.core.errors import InputError
from drwlc.core.io import atomic_write_text, read_json, write_json

TIMES = "times.json"


def detections_path(root, model: str, set_name: str) -> Path:
    return Path(root) / model / f"{set_name}.json"


def write_detections(root, found: dict) -> None:
    """`found` {(model, set): (results, seconds)} written under `root`."""
    times: dict = {}
    for (model, set_name), (results, seconds) in found.items():
        path = detections_path(root, model, set_name)
        path.parent.mkdir(parents=True, exist_ok=True)
        atomic_write_text(path, json.dumps(results))
        times.setdefault(model, {})[set_name] = seconds
    write_json(Path(root) / TIMES, times)


def read_detections(root, model: str, set_name: str) -> tuple[list[dict], float]:
    """(results, seconds) of `model` on `set_name`; InputError when the detect stage made none."""
    path = detections_path(root, model, set_name)
    if not path.is_file():
        raise InputError(f"{path}: no detections of the {model} model on {set_name} (run the detect stage)")
    times = read_json(Path(root) / TIMES, "detection times")
    return read_json(path, "detections"), float(times[model][set_name])
