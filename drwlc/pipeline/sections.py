"""Each params.yaml section and the frozen dataclass that declares its settings (`drwlc.core.config`).

The dataclass is a setting's one declaration (meaning, unit, range, default); params.yaml is
written from it (`drwlc.pipeline.params_yaml`) in this order.
"""

from __future__ import annotations

import importlib

# section -> "module:Class"; imported on use, so reading the list loads no stage's code.
SECTIONS = {
    "capture": "drwlc.capture.config:CaptureConfig",
    "backgrounds": "drwlc.sim.backgrounds:BackgroundsConfig",
    "testsets": "drwlc.testsets.config:TestsetsConfig",
    "nerf_fit": "drwlc.nerf.config:NerfFitConfig",
    "watch": "drwlc.watch.config:WatchConfig",
    "label_boxes": "drwlc.labels.config:LabelBoxesConfig",
    "learn": "drwlc.detr.config:LearnConfig",
    "check": "drwlc.check.config:CheckConfig",
    "crop_pose": "drwlc.croppose.config:CropPoseConfig",
    "evaluate": "drwlc.evaluation.config:EvaluateConfig",
    "refine": "drwlc.refine.config:RefineConfig",
}


def section_class(name: str) -> type:
    """The config dataclass of a params.yaml section."""
    module, cls = SECTIONS[name].split(":")
    return getattr(importlib.import_module(module), cls)
