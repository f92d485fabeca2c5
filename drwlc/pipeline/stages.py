"""The stage registry: each DVC stage's script, inputs, outputs, params, metrics and plots, once.

dvc.yaml is written from it (`drwlc.pipeline.dvc_yaml`); its code deps come from the script's
imports (`drwlc.pipeline.code_deps`) and its params from params.yaml's sections it names. A
stage script (`stages/<name>.py`) takes every path as an option, `--<option> <path>`, in the
order given here, so the paths live here alone.
"""

from __future__ import annotations

from dataclasses import dataclass, field


@dataclass(frozen=True)
class Stage:
    """One DVC stage.

    args: the script's options in order, option -> value (a path, or e.g. learn=...,check=...).
    deps: what it reads besides its code; outs: what DVC caches; reports: small files DVC keeps
    in git (`cache: false`); plots / metrics: declared so (`cache: false`), with their options.
    params: params.yaml sections (every setting they hold) or dotted settings it reads.
    """

    name: str
    summary: str
    args: dict[str, str]
    deps: tuple[str, ...]
    outs: tuple[str, ...] = ()
    reports: tuple[str, ...] = ()
    plots: dict[str, dict] = field(default_factory=dict)
    metrics: tuple[str, ...] = ()
    params: tuple[str, ...] = ()

    @property
    def script(self) -> str:
        return f"stages/{self.name}.py"

    @property
    def cmd(self) -> str:
        return " ".join(["python", self.script] + [f"--{k.replace('_', '-')} {v}" for k, v in self.args.items()])


# label_boxes' morphology, which evaluate's paper protocol applies to its renders too.
MORPHOLOGY = tuple(f"label_boxes.{k}" for k in (
    "T_occ", "T_occ_mode", "blur_kernel", "T_single", "T_single_mode", "T_rect", "close_kernel", "close_kernel_max"))
LIVE = {"x": "step"}  # a dvclive curve folder
MODELS = "learn=data/learn/model.pt,check=data/check/model.pt"  # the models detect and evaluate score
# The sets the evaluation's stages read: which, and those they derive (the rolled sets, the user's own).
SET_CHOICE = ("evaluate.sets", "evaluate.extra_sets")

STAGES = (
    Stage("capture", "the rig's views of the object (simulated, a folder, or photos with poses by SfM)",
          args={"rig": "data/rig", "rig_gt": "data/rig_gt", "heldout": "data/heldout",
                "sheet": "reports/capture/contact_sheet.png", "sfm": "data/sfm", "report": "reports/capture"},
          deps=("${capture.folder}",), outs=("data/rig", "data/rig_gt", "data/heldout", "data/sfm"),
          reports=("reports/capture/sfm.json",),
          plots={"reports/capture/contact_sheet.png": {}, "reports/capture/cameras.png": {},
                 "reports/capture/masks.png": {}},
          params=("capture",)),
    Stage("backgrounds", "object-free room photographs for Checking's composites",
          args={"rig": "data/rig/transforms.json", "out": "data/backgrounds"},
          deps=("${backgrounds.folder}", "data/rig/transforms.json"), outs=("data/backgrounds",),
          params=("backgrounds", "capture.object", "capture.fov_deg")),
    Stage("testsets", "the held-out test sets with exact ground truth",
          args={"rig": "data/rig/transforms.json", "heldout": "data/heldout", "out": "data/test"},
          deps=("data/rig/transforms.json", "data/heldout"), outs=("data/test",),
          params=("testsets", "capture.source", "capture.object", "capture.fov_deg")),
    Stage("nerf_fit", "E-NeRF fitted to the rig, baked into a NerfTree",
          args={"rig": "data/rig", "heldout": "data/heldout", "out": "data/nerf", "reports": "reports/nerf_fit",
                "resume_dir": ".cache/nerf_fit"},
          deps=("data/rig", "data/heldout"), outs=("data/nerf",),
          reports=("reports/nerf_fit/heldout_per_view.json", "reports/nerf_fit/metrics.json"),
          plots={"reports/nerf_fit/live/plots/metrics": LIVE, "reports/nerf_fit/heldout.png": {},
                 "reports/nerf_fit/relit.png": {}},
          params=("nerf_fit",)),
    Stage("watch", "Watching: the NeRF rendered at the strategy's viewpoints",
          args={"nerf": "data/nerf", "rig": "data/rig", "out": "data/watch"},
          deps=("data/nerf", "data/rig/transforms.json"), outs=("data/watch",),
          params=("watch",)),
    Stage("label_boxes", "the paper's morphological boxes on the watch renders (COCO)",
          args={"watch": "data/watch", "labels": "data/labels", "reports": "reports/label_boxes"},
          deps=("data/watch",), outs=("data/labels",), reports=("reports/label_boxes/metrics.json",),
          plots={"reports/label_boxes/labelled.png": {}},
          params=("label_boxes", "capture.object", "capture.source")),
    Stage("learn", "Learning: DETR-DR trained on the labelled renders",
          args={"labels": "data/labels/labels.json", "watch": "data/watch", "out": "data/learn",
                "resume_dir": ".cache/learn", "reports": "reports/learn"},
          deps=("data/labels", "data/watch"), outs=("data/learn",), reports=("reports/learn/metrics.json",),
          plots={"reports/learn/live/plots/metrics": LIVE},
          params=("learn",)),
    Stage("check", "Checking: DETR-DR fine-tuned with the frozen NerfTree and the backgrounds",
          args={"model": "data/learn/model.pt", "nerf": "data/nerf", "watch": "data/watch",
                "backgrounds": "data/backgrounds", "out": "data/check", "resume_dir": ".cache/check",
                "reports": "reports/check"},
          deps=("data/learn", "data/nerf", "data/watch/watch.json", "data/backgrounds"), outs=("data/check",),
          reports=("reports/check/metrics.json",), plots={"reports/check/live/plots/metrics": LIVE},
          params=("check",)),
    Stage("crop_pose", "the crop pose model: a detection's crop to object coordinates, PnP",
          args={"nerf": "data/nerf", "watch": "data/watch", "backgrounds": "data/backgrounds",
                "out": "data/crop_pose", "reports": "reports"},
          deps=("data/nerf", "data/watch/watch.json", "data/backgrounds"), outs=("data/crop_pose",),
          reports=("reports/crop_pose/metrics.json", "reports/crop_pose/predictions.png"),
          plots={"reports/crop_pose/train/plots/metrics": LIVE},
          params=("crop_pose", "capture.symmetry")),
    Stage("paper_set", "the paper protocol's set: NerfTree renders boxed by Eqs. 3 and 4",
          args={"nerf": "data/nerf", "watch": "data/watch", "out": "data/paper_set"},
          deps=("data/nerf", "data/watch/watch.json"), outs=("data/paper_set",),
          params=("evaluate.paper_count", "evaluate.sets") + MORPHOLOGY),
    Stage("detect", "every model on every evaluation set, at each image's own resolution",
          args={"models": MODELS, "test": "data/test", "paper": "data/paper_set", "extra": "data/extra_sets",
                "out": "data/detections", "times": "reports/detect/times.json"},
          deps=("data/learn", "data/check", "data/paper_set", "data/test", "data/extra_sets"),
          outs=("data/detections",), reports=("reports/detect/times.json",),
          params=SET_CHOICE + ("evaluate.score_threshold", "evaluate.top_k", "evaluate.detection")),
    Stage("refine", "the refined model's detections refined by render-and-compare, from its crop pose too",
          args={"detections": "data/detections", "nerf": "data/nerf", "watch": "data/watch", "test": "data/test",
                "paper": "data/paper_set", "extra": "data/extra_sets", "crop_pose": "data/crop_pose/model.pt",
                "out": "data/refined", "times": "reports/refine/times.json"},
          deps=("data/detections", "data/nerf", "data/watch/watch.json", "data/paper_set", "data/test",
                "data/extra_sets", "data/crop_pose"),
          outs=("data/refined",), reports=("reports/refine/times.json",),
          params=SET_CHOICE + ("evaluate.refine_model", "refine")),
    Stage("evaluate", "the detections, crop poses and refinements scored; metrics, tables, figures",
          args={"models": MODELS, "detections": "data/detections", "times": "reports/detect/times.json",
                "refined": "data/refined", "refine_times": "reports/refine/times.json", "nerf": "data/nerf",
                "watch": "data/watch", "test": "data/test", "paper": "data/paper_set", "extra": "data/extra_sets",
                "reports": "reports"},
          deps=("data/learn", "data/check", "data/detections", "reports/detect/times.json", "data/refined",
                "reports/refine/times.json", "data/nerf", "data/watch/watch.json", "data/paper_set", "data/test",
                "data/extra_sets"),
          reports=("reports/tables.md", "reports/evaluate/pr_curve.csv", "reports/evaluate/theta_error_hist.csv",
                   "reports/evaluate/phi_error_hist.csv", "reports/evaluate/pose_errors.csv",
                   "reports/evaluate/metrics.json"),
          metrics=("reports/evaluate/headline",),
          plots={"reports/evaluate/pr.png": {}, "reports/evaluate/errors.png": {},
                 "reports/evaluate/scenes.png": {}, "reports/evaluate/refine.png": {}},
          params=SET_CHOICE + ("evaluate.bootstrap", "evaluate.figure_count", "capture.symmetry")),
)


def stage(name: str) -> Stage:
    """The registered stage called `name`."""
    for s in STAGES:
        if s.name == name:
            return s
    raise KeyError(name)
