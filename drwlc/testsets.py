"""The testsets stage: the held-out `clean` and `scenes` sets (`drwlc.scenes`) with exact ground
truth, and with ``testsets.bop`` the same sets in BOP layout and the object's model (`drwlc.bop`).

Layout under the stage's output (``data/test``)::

    clean/  scenes/  shadows/   COCO annotations.json (boxes, theta/phi/gamma, R, t; K per image),
                                images/, masks/
    <set>/bop/                  test_targets_bop19.json, camera.json,
                                test/000001/{scene_gt, scene_camera, scene_gt_info}.json, rgb/
    models/                     obj_000001.ply (millimetres, rig frame), models_info.json

The sets and the model appear together or not at all (one temporary folder, renamed).
"""

from __future__ import annotations

from pathlib import Path

from drwlc.io import atomic_dir
from drwlc.poses import rig_geometry
from drwlc.scenes import SceneSetConfig, TestsetsConfig, make_clean_test, make_scenes_test, make_shadows_test

SETS = ("clean", "scenes", "shadows")


def write_bop(test_dir: Path, object_urdf: str, sets=SETS) -> None:
    """The BOP layout of each set (``<set>/bop``) and the object's model (``models/``), in mm."""
    from drwlc.bop import write_bop_model, write_bop_set
    from drwlc.mesh import object_mesh

    for name in sets:
        write_bop_set(test_dir / name, test_dir / name / "bop")
    write_bop_model(test_dir / "models", object_mesh(object_urdf))


def run_testsets(cfg: TestsetsConfig, capture, rig, out) -> None:
    """The testsets stage: `clean`, `scenes` and `shadows` under `out`, from the true object, at
    distances around the rig radius the capture recorded in its transforms.json `rig`
    (`drwlc.poses.rig_geometry`), in rooms sized to it."""
    geometry = SceneSetConfig(size=cfg.size, fov_deg=capture.fov_deg, radius=rig_geometry(rig)[0],
                              gamma_range=tuple(cfg.gamma_range), seed=cfg.seed)
    with atomic_dir(Path(out)) as tmp:
        make_clean_test(geometry, cfg.clean_count, tmp / "clean", capture.object)
        make_scenes_test(geometry, cfg.scenes_count, tmp / "scenes", capture.object, cfg.effects, cfg.min_visible)
        if cfg.shadows_count:
            make_shadows_test(geometry, cfg.shadows_count, tmp / "shadows", capture.object, cfg.effects,
                              cfg.min_visible)
        if cfg.bop:
            write_bop(tmp, capture.object, sets=[n for n in SETS if (tmp / n).is_dir()])
