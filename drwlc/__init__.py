"""drwlc: a 3D capture of one object in, a 2D detector with viewpoint (pose) estimation out.

The map of the package, one folder a concern (each imports only the ones above it here):

    core/        config sections and their checks, one-line input errors, atomic files, random
                 streams, the stage scripts' helpers
    geometry/    the viewpoint convention (theta, phi, gamma), 6-DoF pose, intrinsics, symmetry, boxes
    formats/     COCO, BOP, PLY, transforms.json, camera files, the user's own labelled sets
    training/    the one training loop (seeds, resume, DDP, logs, checkpoints) every trainer fills in;
                 the convolution blocks DETR-DR's backbone and CoordNet are built of
    sim/         the pybullet simulator, the assets split (train / eval), rooms, light, camera
                 effects, the backgrounds stage
    composite/   the augmentation check and croppose share: background photos loaded and cropped,
                 procedural textures, cut-outs pasted, occluders, light and shadows, camera noise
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
    pipeline/    the DVC pipeline as data: each params.yaml section's dataclass, the stage registry;
                 params.yaml and dvc.yaml written from them
    cli/         the `drwlc` command line and `Detector`, the library face

A stage's parameters are a frozen dataclass in its package's `config.py`, each setting declared
once there (meaning, unit, range, default); params.yaml is written from those dataclasses and
dvc.yaml from the stage registry (`drwlc.pipeline`). A stage script (`stages/<stage>.py`) parses
its paths, reads its section and calls the package's `stage.run_<stage>`. `Detector` is imported
lazily: `import drwlc` loads nothing else.
"""

import importlib


def __getattr__(name: str):
    # Lazy, and by name: a stage imports its own packages only (dvc.yaml's deps follow them), and
    # `Detector` brings torch, the NerfTree and the refiner.
    if name in ("Detector", "Detection"):
        return getattr(importlib.import_module("drwlc.cli.detector"), name)
    raise AttributeError(f"module 'drwlc' has no attribute {name!r}")


__all__ = ["Detector", "Detection"]
