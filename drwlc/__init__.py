"""drwlc: a 3D capture of one object in, a 2D detector with viewpoint (pose) estimation out.

The map of the package, one folder a concern (each imports only the ones above it here):

    core/        config sections and their checks, one-line input errors, atomic files, random
                 streams, the stage scripts' helpers
    geometry/    the viewpoint convention (theta, phi, gamma), 6-DoF pose, intrinsics, symmetry, boxes
    formats/     COCO, BOP, PLY, transforms.json, camera files, the user's own labelled sets
    training/    what every training loop shares: process context, checkpoints, schedule, logs
    sim/         the pybullet simulator, the assets split (train / eval), rooms, light, camera
                 effects, procedural textures, the backgrounds stage
    capture/     the capture stage: the simulated rig, a user's folder imported into its layout, photos
                 alone (structure from motion, orientation, masks from the geometry)
    testsets/    the test sets with exact ground truth and the testsets stage
    nerf/        E-NeRF: field, samplers, renderer, NerfTree, the compiled marcher; nerf_fit
    watch/       Watching: strategies and rendering the views (the watch stage)
    labels/      the paper's morphological boxes (Eqs. 3-4), their audit (the label_boxes stage)
    detr/        DETR-DR: backbone, transformer, matcher, criterion, pose codes, ONNX; learn
    check/       Checking: DETR-DR fine-tuned with the frozen NerfTree and backgrounds
    refine/      render-and-compare refinement of a detection's 6-DoF pose
    croppose/    the crop pose model: a detection's crop to dense object coordinates (CoordNet), PnP;
                 the crop_pose stage
    evaluation/  the sets, detection, refinement and scoring of them, metrics, tables, figures, the
                 paper's numbers (paper_set, detect, refine, evaluate)
    cli/         the `drwlc` command line and `Detector`, the library face

A stage's parameters are a frozen dataclass in its package's `config.py`; a stage script
(`stages/<stage>.py`) parses its paths, reads its section and calls the package's
`stage.run_<stage>`. `Detector` is imported lazily: `import drwlc` loads nothing else.
"""

import importlib


def __getattr__(name: str):
    # Lazy, and by name: a stage imports its own packages only (dvc.yaml's deps follow them), and
    # `Detector` brings torch, the NerfTree and the refiner.
    if name in ("Detector", "Detection"):
        return getattr(importlib.import_module("drwlc.cli.detector"), name)
    raise AttributeError(f"module 'drwlc' has no attribute {name!r}")


__all__ = ["Detector", "Detection"]
