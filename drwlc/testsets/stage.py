"""The testsets stage: the test sets with exact ground truth, and with ``testsets.bop`` the same
sets in BOP layout and the object's model (`drwlc.formats.bop`).

* From the simulator's object (`drwlc.sim.rooms`, `drwlc.testsets.photos`): ``clean``, the in-house clutter
  sets ``scenes`` and ``shadows`` (drawn from the training part of the assets split), and the
  held-out sets no training input shares: ``photos`` (the object on scikit-image's photographs),
  ``rooms_heldout`` (rooms from the evaluation part of the split) and ``photos_scales`` (the object at
  any distance and place in 640 x 480 and 320 x 240 photographs, `drwlc.testsets.scales`). Rendered only when the
  simulator has the user's object (`simulated`): a simulated capture, or a folder capture whose
  ``capture.object`` the user declares the same object (``testsets.simulated: true``).
* From a real capture's held-out frames (`drwlc.testsets.capture`): ``capture_heldout`` and
  ``capture_composite``.

``sets.json`` lists the sets written and why the others were not, for evaluate and the summary.

Layout under the stage's output (``data/test``)::

    <set>/                      COCO annotations.json (boxes, theta/phi/gamma, R, t; K per image),
                                images/, masks/
    <set>/bop/                  test_targets_bop19.json, camera.json,
                                test/000001/{scene_gt, scene_camera, scene_gt_info}.json, rgb/
    models/                     obj_000001.ply (millimetres, rig frame), models_info.json

The sets and the model appear together or not at all (one temporary folder, renamed).
"""

from __future__ import annotations

from pathlib import Path

from drwlc.core.errors import InputError
from drwlc.core.io import atomic_dir, write_json
from drwlc.formats.transforms_json import rig_geometry
from drwlc.sim.rooms import SceneSetConfig
from drwlc.testsets.capture import CAPTURE_SETS, make_capture_sets
from drwlc.testsets.clean import make_clean_test
from drwlc.testsets.config import TestsetsConfig
from drwlc.testsets.rooms import make_rooms_heldout_test, make_scenes_test, make_shadows_test

SIMULATED_SETS = ("clean", "scenes", "shadows", "photos", "rooms_heldout", "photos_scales")
SETS = SIMULATED_SETS + CAPTURE_SETS


def write_bop(test_dir: Path, object_urdf: str, sets=SETS, model: bool = True) -> None:
    """The BOP layout of each set (``<set>/bop``) and, with `model`, the object's model
    (``models/``, in mm; a real capture has no exact model, so no 6-DoF metrics)."""
    from drwlc.formats.bop import write_bop_model, write_bop_set
    from drwlc.sim.mesh import object_mesh

    for name in sets:
        write_bop_set(test_dir / name, test_dir / name / "bop")
    if model:
        write_bop_model(test_dir / "models", object_mesh(object_urdf))


def simulated(cfg: TestsetsConfig, capture) -> bool:
    """Whether the simulator has the user's object: always for a simulated capture; for a folder
    capture only when the user says ``capture.object`` is that object (``testsets.simulated: true``)."""
    if cfg.simulated == "auto":
        return capture.source == "simulate"
    if cfg.simulated and capture.source != "simulate" and capture.orient != "given":
        raise InputError("params.yaml: testsets.simulated=true renders capture.object in its own axes, but the "
                         f"{capture.source} capture is oriented from its cameras (capture.orient: auto): set "
                         "capture.orient: given for a folder capture in the object's own frame")
    return bool(cfg.simulated)


def _call(job):
    fn, args = job
    return fn(*args)


def run_jobs(jobs: list, workers: int) -> None:
    """Each (function, args) of `jobs`, on `workers` forked processes (one: here, in order). The
    sets draw from their own seeded streams and simulators, so where each runs changes no byte."""
    import multiprocessing

    if workers <= 1 or len(jobs) < 2 or "fork" not in multiprocessing.get_all_start_methods():
        for job in jobs:
            _call(job)
        return
    with multiprocessing.get_context("fork").Pool(min(workers, len(jobs))) as pool:
        pool.map(_call, jobs, chunksize=1)


def run_testsets(cfg: TestsetsConfig, capture, rig, out, heldout=None, workers: int = 1) -> list[str]:
    """The testsets stage (module docstring) under `out`: the simulated sets at distances around
    the rig radius the capture recorded in its transforms.json `rig` (`drwlc.formats.transforms_json.rig_geometry`),
    in rooms sized to it; the capture sets from `heldout`; the sets drawn on `workers` processes (the same
    bytes at any count). Returns the names of the sets written."""
    from drwlc.testsets.photos import make_photos_test
    from drwlc.testsets.scales import ScalesConfig, make_photos_scales_test

    geometry = SceneSetConfig(size=cfg.size, fov_deg=capture.fov_deg, radius=rig_geometry(rig)[0],
                              gamma_range=tuple(cfg.gamma_range), seed=cfg.seed)
    skipped = {}
    with atomic_dir(Path(out)) as tmp:
        if simulated(cfg, capture):
            # The biggest sets first, so that two processes finish together.
            jobs = []
            if cfg.photos_scales_count:
                scales = ScalesConfig(radius=geometry.radius, gamma_range=tuple(cfg.scales_gamma_range),
                                      fov_range=tuple(cfg.scales_fov_range), seed=cfg.seed)
                jobs.append((make_photos_scales_test, (scales, cfg.photos_scales_count, tmp / "photos_scales",
                                                       capture.object, cfg.min_visible)))
            jobs += [(make_clean_test, (geometry, cfg.clean_count, tmp / "clean", capture.object)),
                    (make_scenes_test, (geometry, cfg.scenes_count, tmp / "scenes", capture.object, cfg.effects,
                                        cfg.min_visible))]
            if cfg.shadows_count:
                jobs.append((make_shadows_test, (geometry, cfg.shadows_count, tmp / "shadows", capture.object,
                                                 cfg.effects, cfg.min_visible)))
            if cfg.photos_count:
                jobs.append((make_photos_test, (geometry, cfg.photos_count, tmp / "photos", capture.object,
                                                cfg.min_visible)))
            if cfg.rooms_heldout_count:
                jobs.append((make_rooms_heldout_test, (geometry, cfg.rooms_heldout_count, tmp / "rooms_heldout",
                                                       capture.object, cfg.min_visible)))
            run_jobs(jobs, workers)
        else:
            reason = (f"capture.source: {capture.source}: the simulator's capture.object ({capture.object}) is not "
                      "the captured object (set testsets.simulated: true if it is)")
            skipped.update({name: reason for name in SIMULATED_SETS})
            print(f"testsets: no simulated test sets: {reason}")
        written = [n for n in SIMULATED_SETS if (tmp / n).is_dir()]
        skipped.update({n: "count 0" for n in SIMULATED_SETS if n not in written and n not in skipped})
        captured = make_capture_sets(Path(heldout), tmp, seed=cfg.seed) if heldout is not None else []
        written += captured
        skipped.update({n: "no held-out capture frames (capture.source: folder, capture.heldout_share > 0)"
                        for n in CAPTURE_SETS if n not in captured})
        if cfg.bop and written:
            write_bop(tmp, capture.object, sets=written, model=simulated(cfg, capture))
        write_json(tmp / "sets.json", {"sets": written, "skipped": skipped})
    return written
