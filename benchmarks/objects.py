"""The whole pipeline on six objects of pybullet_data, as DVC experiments: one row an object.

    python benchmarks/objects.py run [--profile full|reduced] [--objects racecar a1 ...] [--seeds 0] [--jobs 2]
    python benchmarks/objects.py table [--profile full] [--out reports/objects.md] [--folder NAME=PATH ...]

`run` queues one experiment an object (and seed) with ``dvc exp run --queue -S
capture.object=<urdf> -S capture.radius=auto -S capture.symmetry=<declared>``, the seed
overrides and the profile's, runs the queue two at a time (``--jobs 2``) and waits for it; an
object already run on this commit is not run again. A new object changes every stage from
`capture` on, so each experiment is the whole pipeline. `table` reads ``dvc exp show --json
--all-commits`` and writes reports/objects.md: a row an object with the NeRF's held-out quality,
the label audit, both models on the exact-ground-truth sets, the refined pose where evaluate
refined, and the time the timed stages took; next to it reports/objects/<name>.png, each object
rendered by `drwlc.sim.simulator.Simulator` from its URDF (the rig's camera and light, no camera effects)
at theta 30, phi 30 deg and its auto rig radius, which needs no experiment output.
``--folder NAME=PATH`` (repeatable) adds a pipeline run outside the queue: a clone of the
repository where `dvc repro` finished on one of the objects (the demo's own run, with its
fixed rig radius, or a clone with an object's overrides), read from its params.yaml and metrics
files; the table's last column says which run each row is.

The objects (`OBJECTS`), chosen to differ; each loads in pybullet, renders in the simulator and
exports a mesh for the BOP model (checked when they were chosen):

* ``racecar/racecar.urdf``: the demo object (auto radius 1.31 against params.yaml's 1.3).
* ``a1/a1.urdf``: legged, the Unitree A1 quadruped standing, thin orange legs under a dark body.
  (laikago/laikago_toes*.urdf were not taken: their toes are spheres of radius 0, which give the
  object's mesh NaN vertices in `drwlc.sim.mesh.object_mesh`.)
* ``kuka_iiwa/model.urdf``: an arm, the KUKA iiwa upright in its zero pose, 1.31 m tall and 0.26 m
  wide, nearly a body of revolution: a quarter turn changes a view by 2-3 grey levels on average
  (the racecar's: 7-19), through the joint housings only. No symmetry is declared (it is not
  exact), so its theta is expected to be hard.
* ``teddy_vhacd.urdf``: organic, a small one-coloured teddy bear (bounding sphere 7 cm).
* ``objects/mug.urdf``: nearly symmetric, a body of revolution whose handle alone tells theta
  (no symmetry declared: the handle breaks it).
* ``table_square/table_square.urdf``: thin legs under a checkered square top, symmetric under a
  half turn (a view changes by 1 grey level; a quarter turn swaps the checker's colours, 16),
  declared ``capture.symmetry: 2`` so evaluate also scores theta modulo 180 deg.

Profiles:

* ``full`` (the default): params.yaml as it is, the default pipeline, with only the object's
  overrides. Time: the demo run's timed stages (nerf_fit, learn, check) took 18 min on the quiet
  2 cores and 35 min on the busy ones (reports/*/metrics.json, docs/experiments.md); capture, backgrounds,
  the test sets, watch, label_boxes and evaluate (with refinement) record no time. Six objects,
  two at a time (x 1.47 for sharing the cores, as measured for Table 1): 1.3-2.6 h for the timed
  stages, plus the untimed ones; an estimate, not a measurement.
* ``reduced``: half the training steps of every trained stage (nerf_fit 500, learn 750, check
  400 with R = 1000), 150 paper-protocol renders and refinement of the first 50 images a set:
  about half the timed stages' time, for a quicker look.
"""

from __future__ import annotations

import sys
from dataclasses import dataclass
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from benchmarks.experiments import cli, matches, newest, seed_overrides, spread  # noqa: E402

NAME_PREFIX = "obj-"
THUMBNAIL_VIEW = (30.0, 30.0)   # (theta, phi) in degrees of each object's thumbnail, at its rig radius
THUMBNAIL_FOLDER = "objects"    # next to the table, which links the thumbnails from there


@dataclass(frozen=True)
class PipelineObject:
    """An object of the benchmark: its short name, its URDF in pybullet_data, why it is in the set
    and its declared symmetry (``capture.symmetry``: None, n-fold or ``continuous``)."""

    name: str
    urdf: str
    kind: str
    symmetry: int | str | None = None

    @property
    def overrides(self) -> list[str]:
        """The ``-S`` overrides that put the pipeline on this object."""
        symmetry = "null" if self.symmetry is None else str(self.symmetry)
        return [f"capture.object={self.urdf}", "capture.radius=auto", f"capture.symmetry={symmetry}"]


OBJECTS = (
    PipelineObject("racecar", "racecar/racecar.urdf", "the demo object: a car"),
    PipelineObject("a1", "a1/a1.urdf", "legged: a quadruped robot"),
    PipelineObject("kuka", "kuka_iiwa/model.urdf", "an arm, upright: tall, thin, nearly a body of revolution"),
    PipelineObject("teddy", "teddy_vhacd.urdf", "organic: a small teddy bear"),
    PipelineObject("mug", "objects/mug.urdf", "nearly symmetric: only the handle tells theta"),
    PipelineObject("table_square", "table_square/table_square.urdf", "thin legs, symmetric under a half turn", 2),
)
NAMES = tuple(o.name for o in OBJECTS)
PROFILES = {
    "full": [],
    "reduced": ["nerf_fit.steps=500", "learn.steps=750", "check.steps=400", "check.R=1000",
                "evaluate.paper_count=150", "refine.subset=50"],
}


def metric(stage: str, *path: str):
    """A column's reader: the experiment's value at `path` of `stage`'s metrics file."""
    return lambda exp: exp.metric(stage, *path)


def timed_minutes(exp) -> float | None:
    """Minutes of the stages that record their time (nerf_fit, learn, check); None unless all three did."""
    seconds = [exp.metric("nerf_fit", "stage_seconds"), exp.metric("learn", "train_seconds"),
               exp.metric("check", "seconds")]
    return None if None in seconds else sum(seconds) / 60.0


# (label, reader, digits). NerfTree quality on the held-out views; the audit of label_boxes
# against the true boxes; `clean` and `scenes` have exact ground truth (evaluate).
COLUMNS = (
    ("NeRF PSNR (dB)", metric("nerf_fit", "tree", "psnr"), 2),
    ("NeRF mask IoU", metric("nerf_fit", "tree", "mask_iou"), 3),
    ("label box IoU", metric("label_boxes", "box_iou_mean"), 3),
    ("check clean mAP", metric("evaluate", "check", "clean", "map"), 3),
    ("check clean AP50", metric("evaluate", "check", "clean", "ap50"), 3),
    ("check clean theta med", metric("evaluate", "check", "clean", "theta_median_deg"), 2),
    ("... modulo symmetry", metric("evaluate", "check", "clean", "theta_sym_median_deg"), 2),
    ("check clean phi med", metric("evaluate", "check", "clean", "phi_median_deg"), 2),
    # Recall at 15 deg: the share of found objects within 15 deg, the detector's viewpoint and one
    # of the refiner's first five template matches.
    ("check clean top-1 recall", metric("evaluate", "check", "clean", "top1_recall_15deg"), 2),
    ("template clean top-5 recall", metric("evaluate", "refined", "clean", "template_top5_recall_15deg"), 2),
    ("refined clean theta med", metric("evaluate", "refined", "clean", "theta_median_deg"), 2),
    ("refined ... modulo symmetry", metric("evaluate", "refined", "clean", "theta_sym_median_deg"), 2),
    ("refined clean phi med", metric("evaluate", "refined", "clean", "phi_median_deg"), 2),
    ("refined clean ADD-0.1d", metric("evaluate", "refined", "clean", "add_recall"), 3),
    ("check scenes AP50", metric("evaluate", "check", "scenes", "ap50"), 3),
    ("check scenes theta med", metric("evaluate", "check", "scenes", "theta_median_deg"), 2),
    ("refined scenes theta med", metric("evaluate", "refined", "scenes", "theta_median_deg"), 2),
    ("learn clean mAP", metric("evaluate", "learn", "clean", "map"), 3),
    # Whether the pose heads learned at all: the theta term starts near 6.4 (weight 5 x the L1 of
    # a target's (sin, cos) from the raw pair's start at the origin) and the racecar's ends under 1.
    ("learn final theta loss", metric("learn", "final_theta"), 2),
    ("timed stages (min)", timed_minutes, 1),
)


def plan(profile: str, seeds, objects=NAMES) -> list[tuple[str, list[str]]]:
    """(experiment name, overrides) of each object of `objects` (names) at each seed."""
    return [(f"{NAME_PREFIX}{profile}-{o.name}-s{seed}", [*o.overrides, *seed_overrides(seed), *PROFILES[profile]])
            for o in OBJECTS if o.name in objects for seed in seeds]


def object_of(exp) -> PipelineObject | None:
    """The benchmark object an experiment ran on, with its overrides (None for another); a
    folder's run (``--folder``) may have a fixed rig radius instead of ``auto`` (the row says which)."""
    urdf = exp.param("capture.object")
    found = next((o for o in OBJECTS if o.urdf == urdf), None)
    if found is None:
        return None
    overrides = found.overrides if exp.folder is None else [o for o in found.overrides if "radius" not in o]
    return found if matches(exp, overrides) else None


def run_key(exp):
    """(object name, seed) of a benchmark experiment, or None for another."""
    obj = object_of(exp)
    return None if obj is None else (obj.name, exp.param("learn.seed"))


def runs_of(exps, profile: str) -> dict:
    """{(object name, seed): the newest finished experiment of `profile` on that object}. The name
    says the profile too: ``full`` overrides nothing, so its params alone would also match others."""
    prefix = f"{NAME_PREFIX}{profile}-"
    ours = [e for e in exps if (e.name.startswith(prefix) or e.folder is not None) and matches(e, PROFILES[profile])]
    return newest(ours, run_key)


def run_of(exp) -> str:
    """Where a row's number came from: the queue's experiment name and commit, or a folder's run
    (``--folder``) with its rig radius when it is not ``auto``."""
    radius = exp.param("capture.radius")
    fixed = f", capture.radius {radius}" if radius not in (None, "auto") else ""
    return f"{exp.name} @ {exp.rev[:7]}{fixed}" + (" (a folder's run)" if exp.folder else "")


def row(obj: PipelineObject, seeds_of: list) -> str:
    """The table's line of one object: thumbnail, name, URDF, symmetry, each column over its
    seeds and the runs they came from."""
    cells = [spread(read(e) for e in seeds_of).text(digits) for _, read, digits in COLUMNS]
    symmetry = "-" if obj.symmetry is None else str(obj.symmetry)
    runs = "; ".join(run_of(e) for e in seeds_of) or "-"
    return (f"| ![{obj.name}]({THUMBNAIL_FOLDER}/{obj.name}.png) | {obj.name} | `{obj.urdf}` | {symmetry} | "
            + " | ".join(cells) + f" | {runs} |")


def table(exps, profile: str) -> str:
    """reports/objects.md from the experiments (`benchmarks.experiments.Experiment`) of `profile`."""
    runs = runs_of(exps, profile)
    seeds = sorted({seed for _, seed in runs}, key=str)
    lines = ["# The pipeline on other objects", "",
             f"Profile `{profile}` of benchmarks/objects.py: {' '.join(PROFILES[profile]) or 'params.yaml as is'}; "
             "every object with `capture.radius=auto` (the rig sized to it) and its declared `capture.symmetry`.",
             f"Seeds: {', '.join(map(str, seeds)) or 'none run yet'} (learn.seed, check.seed, watch.seed). "
             "Over several seeds a cell reads mean ± half the range; `-`: not run, or not in the metrics.", "",
             "NeRF: the NerfTree on the held-out exact views (reports/nerf_fit). Label box IoU: label_boxes' boxes "
             "against the true object's, mean. `clean` (random viewpoints on the white backdrop) and `scenes` "
             "(cluttered rooms) have exact ground truth; mAP is COCO 0.5:0.95; angle errors are medians in degrees, "
             "theta also modulo the declared symmetry. `refined`: the check model's poses refined by "
             "render-and-compare (evaluate.refine_model), where evaluate refined. Timed stages: nerf_fit, learn and "
             "check as each records its seconds (capture, backgrounds, test sets, watch, label_boxes and evaluate "
             "record none). Learn final theta loss: learn's theta term at its last step (about 6.4, the L1 distance "
             "of the raw (sin, cos) pair's start at the origin, before the pose heads learn anything; 8.1 on runs "
             "from before 2099402, whose loss normalised the pair).", "",
             "| | object | URDF | symmetry | " + " | ".join(label for label, _, _ in COLUMNS) + " | run |",
             "|---|---|---|---|" + "---|" * (len(COLUMNS) + 1)]
    for obj in OBJECTS:
        lines.append(row(obj, [e for (name, _), e in runs.items() if name == obj.name]))
    lines += ["", "The objects:", ""] + [f"- {o.name} (`{o.urdf}`): {o.kind}." for o in OBJECTS]
    return "\n".join(lines) + "\n"


def thumbnail(obj: PipelineObject, params: str = "params.yaml"):
    """The object rendered as the rig sees it (params.yaml's capture camera and light, the object's
    overrides, no camera effects) from `THUMBNAIL_VIEW` at its rig radius: RGB (size, size, 3) uint8."""
    import numpy as np

    from drwlc.capture.config import CaptureConfig
    from drwlc.core.config import from_params
    from drwlc.core.io import load_params
    from drwlc.sim.simulator import Simulator

    section = {**(load_params(params).get("capture") or {}), "object": obj.urdf, "radius": "auto",
               "symmetry": obj.symmetry}
    cfg = from_params(CaptureConfig, section, "capture", file=params)
    with Simulator(cfg.object, cfg.lighting()) as sim:
        view = np.array([[*THUMBNAIL_VIEW, cfg.rig_radius(sim.bounding_radius)]])
        rgb, _ = sim.render_viewpoints(view, cfg.size, cfg.fov_deg)
    return rgb[0]


def write_thumbnails(folder: Path, objects=OBJECTS, params: str = "params.yaml") -> None:
    """`folder`/objects/<name>.png for each object (the table links them from there)."""
    from drwlc.core.io import write_png

    out = Path(folder) / THUMBNAIL_FOLDER
    out.mkdir(parents=True, exist_ok=True)
    for obj in objects:
        write_png(out / f"{obj.name}.png", thumbnail(obj, params))


def main(argv=None) -> None:
    cli(__doc__, PROFILES, "full", "reports/objects.md", plan, table, argv,
        choices={"objects": (NAMES, "a part of the set (the other rows stay empty until run)")},
        assets=write_thumbnails)


if __name__ == "__main__":
    main()
