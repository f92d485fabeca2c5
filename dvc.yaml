# Written by `drwlc dvc-yaml` from the stage registry (drwlc/pipeline/stages.py): edit the registry,
# then run it; `drwlc dvc-yaml --check` (in the suite) fails when this file is not what it writes.
# Code deps are the modules each stage script can import; params are listed leaf by leaf, never as
# whole sections: DVC 3.67 restores stale outputs from its run cache when a dict-valued param
# changes (treeverse/dvc#10296). Only evaluate's headline is declared as `metrics`, so `dvc metrics
# show` stays a table a terminal can hold; every stage's full metrics.json is a `cache: false` out.
stages:
  capture:  # the rig's views of the object (simulated, a folder, or photos with poses by SfM)
    cmd: >-
      python stages/capture.py --rig data/rig --rig-gt data/rig_gt --heldout data/heldout --sheet reports/capture/contact_sheet.png --sfm data/sfm --report reports/capture
    deps:
      - stages/capture.py
      - drwlc/__init__.py
      - drwlc/capture/__init__.py
      - drwlc/capture/config.py
      - drwlc/capture/figures.py
      - drwlc/capture/folder.py
      - drwlc/capture/masks.py
      - drwlc/capture/orient.py
      - drwlc/capture/photos.py
      - drwlc/capture/sfm.py
      - drwlc/capture/simulate.py
      - drwlc/capture/stage.py
      - drwlc/core/__init__.py
      - drwlc/core/config.py
      - drwlc/core/errors.py
      - drwlc/core/io.py
      - drwlc/core/machine.py
      - drwlc/core/seeds.py
      - drwlc/core/stage.py
      - drwlc/formats/__init__.py
      - drwlc/formats/camera_file.py
      - drwlc/formats/coco.py
      - drwlc/formats/ply.py
      - drwlc/formats/transforms_json.py
      - drwlc/geometry/__init__.py
      - drwlc/geometry/boxes.py
      - drwlc/geometry/intrinsics.py
      - drwlc/geometry/pose6d.py
      - drwlc/geometry/symmetry.py
      - drwlc/geometry/viewpoint.py
      - drwlc/sim/__init__.py
      - drwlc/sim/effects.py
      - drwlc/sim/simulator.py
      - ${capture.folder}
    params:
      - capture.source
      - capture.folder
      - capture.object
      - capture.size
      - capture.fov_deg
      - capture.radius
      - capture.fill
      - capture.symmetry
      - capture.heldout_views
      - capture.heldout_share
      - capture.seed
      - capture.effects.exposure_jitter
      - capture.effects.white_balance_jitter
      - capture.effects.noise_std
      - capture.effects.blur_sigma
      - capture.orient
      - capture.scale
      - capture.masks
      - capture.sfm.camera_model
      - capture.sfm.min_registered
    outs:
    - data/rig
    - data/rig_gt
    - data/heldout
    - data/sfm
    - reports/capture/sfm.json:
        cache: false
    plots:
      - reports/capture/contact_sheet.png:
          cache: false
      - reports/capture/cameras.png:
          cache: false
      - reports/capture/masks.png:
          cache: false

  backgrounds:  # object-free room photographs for Checking's composites
    cmd: >-
      python stages/backgrounds.py --rig data/rig/transforms.json --out data/backgrounds
    deps:
      - stages/backgrounds.py
      - drwlc/__init__.py
      - drwlc/capture/__init__.py
      - drwlc/capture/config.py
      - drwlc/core/__init__.py
      - drwlc/core/config.py
      - drwlc/core/errors.py
      - drwlc/core/io.py
      - drwlc/core/seeds.py
      - drwlc/core/stage.py
      - drwlc/formats/__init__.py
      - drwlc/formats/camera_file.py
      - drwlc/formats/transforms_json.py
      - drwlc/geometry/__init__.py
      - drwlc/geometry/intrinsics.py
      - drwlc/geometry/pose6d.py
      - drwlc/geometry/symmetry.py
      - drwlc/geometry/viewpoint.py
      - drwlc/sim/__init__.py
      - drwlc/sim/assets.py
      - drwlc/sim/backgrounds.py
      - drwlc/sim/effects.py
      - drwlc/sim/lighting.py
      - drwlc/sim/rooms.py
      - drwlc/sim/simulator.py
      - ${backgrounds.folder}
      - data/rig/transforms.json
    params:
      - backgrounds.source
      - backgrounds.folder
      - backgrounds.count
      - backgrounds.size
      - backgrounds.seed
      - backgrounds.effects.exposure_jitter
      - backgrounds.effects.white_balance_jitter
      - backgrounds.effects.noise_std
      - backgrounds.effects.blur_sigma
      - capture.object
      - capture.fov_deg
    outs:
    - data/backgrounds

  testsets:  # the held-out test sets with exact ground truth
    cmd: >-
      python stages/testsets.py --rig data/rig/transforms.json --heldout data/heldout --out data/test
    deps:
      - stages/testsets.py
      - drwlc/__init__.py
      - drwlc/capture/__init__.py
      - drwlc/capture/config.py
      - drwlc/core/__init__.py
      - drwlc/core/config.py
      - drwlc/core/errors.py
      - drwlc/core/io.py
      - drwlc/core/machine.py
      - drwlc/core/seeds.py
      - drwlc/core/stage.py
      - drwlc/formats/__init__.py
      - drwlc/formats/bop.py
      - drwlc/formats/camera_file.py
      - drwlc/formats/coco.py
      - drwlc/formats/ply.py
      - drwlc/formats/transforms_json.py
      - drwlc/geometry/__init__.py
      - drwlc/geometry/boxes.py
      - drwlc/geometry/intrinsics.py
      - drwlc/geometry/pose6d.py
      - drwlc/geometry/symmetry.py
      - drwlc/geometry/viewpoint.py
      - drwlc/sim/__init__.py
      - drwlc/sim/assets.py
      - drwlc/sim/effects.py
      - drwlc/sim/lighting.py
      - drwlc/sim/mesh.py
      - drwlc/sim/rooms.py
      - drwlc/sim/simulator.py
      - drwlc/testsets/__init__.py
      - drwlc/testsets/capture.py
      - drwlc/testsets/clean.py
      - drwlc/testsets/config.py
      - drwlc/testsets/framing.py
      - drwlc/testsets/photos.py
      - drwlc/testsets/rooms.py
      - drwlc/testsets/scales.py
      - drwlc/testsets/stage.py
      - data/rig/transforms.json
      - data/heldout
    params:
      - testsets.clean_count
      - testsets.scenes_count
      - testsets.shadows_count
      - testsets.photos_count
      - testsets.rooms_heldout_count
      - testsets.photos_scales_count
      - testsets.simulated
      - testsets.size
      - testsets.seed
      - testsets.bop
      - capture.source
      - capture.object
      - capture.fov_deg
    outs:
    - data/test

  nerf_fit:  # E-NeRF fitted to the rig, baked into a NerfTree
    cmd: >-
      python stages/nerf_fit.py --rig data/rig --heldout data/heldout --out data/nerf --reports reports/nerf_fit --resume-dir .cache/nerf_fit
    deps:
      - stages/nerf_fit.py
      - drwlc/__init__.py
      - drwlc/core/__init__.py
      - drwlc/core/config.py
      - drwlc/core/errors.py
      - drwlc/core/io.py
      - drwlc/core/machine.py
      - drwlc/core/stage.py
      - drwlc/formats/__init__.py
      - drwlc/formats/camera_file.py
      - drwlc/formats/transforms_json.py
      - drwlc/geometry/__init__.py
      - drwlc/geometry/intrinsics.py
      - drwlc/geometry/pose6d.py
      - drwlc/geometry/viewpoint.py
      - drwlc/nerf
      - drwlc/training/__init__.py
      - drwlc/training/checkpoint.py
      - drwlc/training/dist.py
      - drwlc/training/log.py
      - drwlc/training/prefetch.py
      - drwlc/training/schedule.py
      - drwlc/training/step.py
      - drwlc/training/trainer.py
      - data/rig
      - data/heldout
    params:
      - nerf_fit.seed
      - nerf_fit.device
      - nerf_fit.aabb
      - nerf_fit.hull
      - nerf_fit.grid_levels
      - nerf_fit.grid_features
      - nerf_fit.hidden
      - nerf_fit.coarse_res
      - nerf_fit.occupancy_interval
      - nerf_fit.steps
      - nerf_fit.batch_rays
      - nerf_fit.lr_grid
      - nerf_fit.lr_mlp
      - nerf_fit.appearance
      - nerf_fit.log_every
      - nerf_fit.checkpoint_every
      - nerf_fit.report_batch
      - nerf_fit.figure_count
    outs:
    - data/nerf
    - reports/nerf_fit/heldout_per_view.json:
        cache: false
    - reports/nerf_fit/metrics.json:
        cache: false
    plots:
      - reports/nerf_fit/live/plots/metrics:
          cache: false
          x: step
      - reports/nerf_fit/heldout.png:
          cache: false
      - reports/nerf_fit/relit.png:
          cache: false

  watch:  # Watching: the NeRF rendered at the strategy's viewpoints
    cmd: >-
      python stages/watch.py --nerf data/nerf --rig data/rig --out data/watch
    deps:
      - stages/watch.py
      - drwlc/__init__.py
      - drwlc/core/__init__.py
      - drwlc/core/config.py
      - drwlc/core/errors.py
      - drwlc/core/forked.py
      - drwlc/core/io.py
      - drwlc/core/machine.py
      - drwlc/core/stage.py
      - drwlc/formats/__init__.py
      - drwlc/formats/camera_file.py
      - drwlc/formats/transforms_json.py
      - drwlc/geometry/__init__.py
      - drwlc/geometry/intrinsics.py
      - drwlc/geometry/pose6d.py
      - drwlc/geometry/viewpoint.py
      - drwlc/nerf/__init__.py
      - drwlc/nerf/artifact.py
      - drwlc/nerf/field.py
      - drwlc/nerf/march.py
      - drwlc/nerf/march_kernels.py
      - drwlc/nerf/numba_cache.py
      - drwlc/nerf/occupancy.py
      - drwlc/nerf/rays.py
      - drwlc/nerf/render.py
      - drwlc/nerf/sampling.py
      - drwlc/nerf/sh.py
      - drwlc/nerf/tree.py
      - drwlc/watch
      - data/nerf
      - data/rig/transforms.json
    params:
      - watch.strategy
      - watch.theta_step
      - watch.phi_step
      - watch.gamma
      - watch.fov_deg
      - watch.size
      - watch.batch_size
      - watch.random_distribution
      - watch.seed
    outs:
    - data/watch

  label_boxes:  # the paper's morphological boxes on the watch renders (COCO)
    cmd: >-
      python stages/label_boxes.py --watch data/watch --labels data/labels --reports reports/label_boxes
    deps:
      - stages/label_boxes.py
      - drwlc/__init__.py
      - drwlc/capture/__init__.py
      - drwlc/capture/config.py
      - drwlc/core/__init__.py
      - drwlc/core/config.py
      - drwlc/core/errors.py
      - drwlc/core/forked.py
      - drwlc/core/io.py
      - drwlc/core/machine.py
      - drwlc/core/stage.py
      - drwlc/formats/__init__.py
      - drwlc/formats/coco.py
      - drwlc/geometry/__init__.py
      - drwlc/geometry/boxes.py
      - drwlc/geometry/intrinsics.py
      - drwlc/geometry/pose6d.py
      - drwlc/geometry/symmetry.py
      - drwlc/geometry/viewpoint.py
      - drwlc/labels
      - drwlc/sim/__init__.py
      - drwlc/sim/effects.py
      - drwlc/sim/simulator.py
      - drwlc/watch/__init__.py
      - drwlc/watch/folder.py
      - data/watch
    params:
      - label_boxes.T_occ
      - label_boxes.T_occ_mode
      - label_boxes.T_single
      - label_boxes.T_single_mode
      - label_boxes.T_rect
      - label_boxes.blur_kernel
      - label_boxes.close_kernel
      - label_boxes.close_kernel_max
      - label_boxes.audit
      - label_boxes.audit_object
      - label_boxes.figure_count
      - capture.object
      - capture.source
    outs:
    - data/labels
    - reports/label_boxes/metrics.json:
        cache: false
    plots:
      - reports/label_boxes/labelled.png:
          cache: false

  learn:  # Learning: DETR-DR trained on the labelled renders
    cmd: >-
      python stages/learn.py --labels data/labels/labels.json --watch data/watch --out data/learn --resume-dir .cache/learn --reports reports/learn
    deps:
      - stages/learn.py
      - drwlc/__init__.py
      - drwlc/core/__init__.py
      - drwlc/core/config.py
      - drwlc/core/errors.py
      - drwlc/core/io.py
      - drwlc/core/machine.py
      - drwlc/core/stage.py
      - drwlc/detr/__init__.py
      - drwlc/detr/augment.py
      - drwlc/detr/backbone.py
      - drwlc/detr/box_ops.py
      - drwlc/detr/checkpoint.py
      - drwlc/detr/config.py
      - drwlc/detr/criterion.py
      - drwlc/detr/data.py
      - drwlc/detr/engine.py
      - drwlc/detr/matcher.py
      - drwlc/detr/model.py
      - drwlc/detr/pose.py
      - drwlc/detr/position_encoding.py
      - drwlc/detr/train.py
      - drwlc/detr/transformer.py
      - drwlc/formats/__init__.py
      - drwlc/formats/coco.py
      - drwlc/geometry/__init__.py
      - drwlc/geometry/viewpoint.py
      - drwlc/sim/__init__.py
      - drwlc/sim/effects.py
      - drwlc/training
      - drwlc/watch/__init__.py
      - drwlc/watch/folder.py
      - data/labels
      - data/watch
    params:
      - learn.seed
      - learn.device
      - learn.nproc
      - learn.model.input_size
      - learn.model.channels
      - learn.model.d_model
      - learn.model.nhead
      - learn.model.enc_layers
      - learn.model.dec_layers
      - learn.model.ffn_dim
      - learn.model.dropout
      - learn.model.num_queries
      - learn.model.gamma_ref
      - learn.steps
      - learn.epochs
      - learn.batch_size
      - learn.lr
      - learn.lr_min_ratio
      - learn.warmup_steps
      - learn.weight_decay
      - learn.grad_clip
      - learn.loss.ce
      - learn.loss.bbox
      - learn.loss.giou
      - learn.loss.theta
      - learn.loss.phi
      - learn.loss.gamma
      - learn.loss.eos_coef
      - learn.loss.aux
      - learn.matcher.cost_class
      - learn.matcher.cost_bbox
      - learn.matcher.cost_giou
      - learn.augment.enabled
      - learn.augment.scale
      - learn.augment.shift
      - learn.augment.background
      - learn.augment.white_prob
      - learn.augment.min_visible
      - learn.augment.effects.exposure_jitter
      - learn.augment.effects.white_balance_jitter
      - learn.augment.effects.noise_std
      - learn.augment.effects.blur_sigma
      - learn.checkpoint_every
      - learn.log_every
    outs:
    - data/learn
    - reports/learn/metrics.json:
        cache: false
    plots:
      - reports/learn/live/plots/metrics:
          cache: false
          x: step

  check:  # Checking: DETR-DR fine-tuned with the frozen NerfTree and the backgrounds
    cmd: >-
      python stages/check.py --model data/learn/model.pt --nerf data/nerf --watch data/watch --backgrounds data/backgrounds --out data/check --resume-dir .cache/check --reports reports/check
    deps:
      - stages/check.py
      - drwlc/__init__.py
      - drwlc/check
      - drwlc/composite/__init__.py
      - drwlc/composite/backgrounds.py
      - drwlc/composite/paste.py
      - drwlc/core/__init__.py
      - drwlc/core/config.py
      - drwlc/core/errors.py
      - drwlc/core/io.py
      - drwlc/core/machine.py
      - drwlc/core/stage.py
      - drwlc/detr/__init__.py
      - drwlc/detr/augment.py
      - drwlc/detr/backbone.py
      - drwlc/detr/box_ops.py
      - drwlc/detr/checkpoint.py
      - drwlc/detr/config.py
      - drwlc/detr/criterion.py
      - drwlc/detr/data.py
      - drwlc/detr/engine.py
      - drwlc/detr/inference.py
      - drwlc/detr/matcher.py
      - drwlc/detr/model.py
      - drwlc/detr/pose.py
      - drwlc/detr/position_encoding.py
      - drwlc/detr/transformer.py
      - drwlc/formats/__init__.py
      - drwlc/formats/coco.py
      - drwlc/geometry/__init__.py
      - drwlc/geometry/boxes.py
      - drwlc/geometry/intrinsics.py
      - drwlc/geometry/viewpoint.py
      - drwlc/labels/__init__.py
      - drwlc/labels/morphology.py
      - drwlc/nerf/__init__.py
      - drwlc/nerf/artifact.py
      - drwlc/nerf/field.py
      - drwlc/nerf/march.py
      - drwlc/nerf/march_kernels.py
      - drwlc/nerf/numba_cache.py
      - drwlc/nerf/occupancy.py
      - drwlc/nerf/rays.py
      - drwlc/nerf/render.py
      - drwlc/nerf/sampling.py
      - drwlc/nerf/sh.py
      - drwlc/nerf/tree.py
      - drwlc/sim/__init__.py
      - drwlc/sim/effects.py
      - drwlc/training
      - drwlc/watch/__init__.py
      - drwlc/watch/folder.py
      - data/learn
      - data/nerf
      - data/watch/watch.json
      - data/backgrounds
    params:
      - check.seed
      - check.device
      - check.steps
      - check.R
      - check.pool_size
      - check.render_batch
      - check.render_size
      - check.fov_deg
      - check.gamma_range
      - check.pose_batch
      - check.composite_batch
      - check.pose_augment
      - check.lr
      - check.lr_min_ratio
      - check.warmup_steps
      - check.weight_decay
      - check.grad_clip
      - check.loss.iou
      - check.loss.gamma
      - check.loss.ce
      - check.loss.giou
      - check.loss.bbox
      - check.loss.eos_coef
      - check.render_detection
      - check.composite_pose
      - check.checkpoint_every
      - check.log_every
      - check.composite.mask
      - check.composite.objects
      - check.composite.empty
      - check.composite.aspect
      - check.composite.scale
      - check.composite.min_visible
      - check.composite.camera_effects
      - check.composite.border
    outs:
    - data/check
    - reports/check/metrics.json:
        cache: false
    plots:
      - reports/check/live/plots/metrics:
          cache: false
          x: step

  crop_pose:  # the crop pose model: a detection's crop to object coordinates, PnP
    cmd: >-
      python stages/crop_pose.py --nerf data/nerf --watch data/watch --backgrounds data/backgrounds --out data/crop_pose --reports reports
    deps:
      - stages/crop_pose.py
      - drwlc/__init__.py
      - drwlc/capture/__init__.py
      - drwlc/capture/config.py
      - drwlc/composite/__init__.py
      - drwlc/composite/backgrounds.py
      - drwlc/composite/light.py
      - drwlc/composite/noise.py
      - drwlc/composite/occluders.py
      - drwlc/composite/textures.py
      - drwlc/core/__init__.py
      - drwlc/core/config.py
      - drwlc/core/errors.py
      - drwlc/core/io.py
      - drwlc/core/machine.py
      - drwlc/core/seeds.py
      - drwlc/core/stage.py
      - drwlc/croppose
      - drwlc/geometry/__init__.py
      - drwlc/geometry/boxes.py
      - drwlc/geometry/intrinsics.py
      - drwlc/geometry/pose6d.py
      - drwlc/geometry/symmetry.py
      - drwlc/geometry/viewpoint.py
      - drwlc/nerf/__init__.py
      - drwlc/nerf/artifact.py
      - drwlc/nerf/field.py
      - drwlc/nerf/march.py
      - drwlc/nerf/march_kernels.py
      - drwlc/nerf/numba_cache.py
      - drwlc/nerf/occupancy.py
      - drwlc/nerf/rays.py
      - drwlc/nerf/render.py
      - drwlc/nerf/sampling.py
      - drwlc/nerf/sh.py
      - drwlc/nerf/tree.py
      - drwlc/sim/__init__.py
      - drwlc/sim/effects.py
      - drwlc/sim/simulator.py
      - drwlc/training
      - drwlc/watch/__init__.py
      - drwlc/watch/folder.py
      - data/nerf
      - data/watch/watch.json
      - data/backgrounds
    params:
      - crop_pose.seed
      - crop_pose.size
      - crop_pose.margin
      - crop_pose.channels
      - crop_pose.views
      - crop_pose.render_batch
      - crop_pose.gamma_range
      - crop_pose.roll_deg
      - crop_pose.fov_range
      - crop_pose.steps
      - crop_pose.batch_size
      - crop_pose.lr
      - crop_pose.warmup_steps
      - crop_pose.heldout
      - crop_pose.log_every
      - capture.symmetry
    outs:
    - data/crop_pose
    - reports/crop_pose/metrics.json:
        cache: false
    - reports/crop_pose/predictions.png:
        cache: false
    plots:
      - reports/crop_pose/train/plots/metrics:
          cache: false
          x: step

  paper_set:  # the paper protocol's set: NerfTree renders boxed by Eqs. 3 and 4
    cmd: >-
      python stages/paper_set.py --nerf data/nerf --watch data/watch --out data/paper_set
    deps:
      - stages/paper_set.py
      - drwlc/__init__.py
      - drwlc/core/__init__.py
      - drwlc/core/config.py
      - drwlc/core/errors.py
      - drwlc/core/forked.py
      - drwlc/core/io.py
      - drwlc/core/machine.py
      - drwlc/core/stage.py
      - drwlc/detr/__init__.py
      - drwlc/detr/augment.py
      - drwlc/detr/backbone.py
      - drwlc/detr/box_ops.py
      - drwlc/detr/checkpoint.py
      - drwlc/detr/config.py
      - drwlc/detr/criterion.py
      - drwlc/detr/data.py
      - drwlc/detr/inference.py
      - drwlc/detr/matcher.py
      - drwlc/detr/model.py
      - drwlc/detr/multiscale.py
      - drwlc/detr/pose.py
      - drwlc/detr/position_encoding.py
      - drwlc/detr/transformer.py
      - drwlc/evaluation/__init__.py
      - drwlc/evaluation/config.py
      - drwlc/evaluation/paper_stage.py
      - drwlc/formats/__init__.py
      - drwlc/formats/coco.py
      - drwlc/geometry/__init__.py
      - drwlc/geometry/boxes.py
      - drwlc/geometry/intrinsics.py
      - drwlc/geometry/viewpoint.py
      - drwlc/labels/__init__.py
      - drwlc/labels/config.py
      - drwlc/labels/label_set.py
      - drwlc/labels/morphology.py
      - drwlc/nerf/__init__.py
      - drwlc/nerf/artifact.py
      - drwlc/nerf/field.py
      - drwlc/nerf/march.py
      - drwlc/nerf/march_kernels.py
      - drwlc/nerf/numba_cache.py
      - drwlc/nerf/occupancy.py
      - drwlc/nerf/rays.py
      - drwlc/nerf/render.py
      - drwlc/nerf/sampling.py
      - drwlc/nerf/sh.py
      - drwlc/nerf/tree.py
      - drwlc/sim/__init__.py
      - drwlc/sim/effects.py
      - drwlc/training/__init__.py
      - drwlc/training/blocks.py
      - drwlc/training/checkpoint.py
      - drwlc/training/dist.py
      - drwlc/training/schedule.py
      - drwlc/watch/__init__.py
      - drwlc/watch/config.py
      - drwlc/watch/folder.py
      - drwlc/watch/render.py
      - drwlc/watch/strategies.py
      - data/nerf
      - data/watch/watch.json
    params:
      - evaluate.paper_count
      - evaluate.sets
      - label_boxes.T_occ
      - label_boxes.T_occ_mode
      - label_boxes.blur_kernel
      - label_boxes.T_single
      - label_boxes.T_single_mode
      - label_boxes.T_rect
      - label_boxes.close_kernel
      - label_boxes.close_kernel_max
    outs:
    - data/paper_set

  detect:  # every model on every evaluation set, at each image's own resolution
    cmd: >-
      python stages/detect.py --models learn=data/learn/model.pt,check=data/check/model.pt --test data/test --paper data/paper_set --extra data/extra_sets --out data/detections --times reports/detect/times.json
    deps:
      - stages/detect.py
      - drwlc/__init__.py
      - drwlc/core/__init__.py
      - drwlc/core/config.py
      - drwlc/core/errors.py
      - drwlc/core/forked.py
      - drwlc/core/io.py
      - drwlc/core/machine.py
      - drwlc/core/stage.py
      - drwlc/detr/__init__.py
      - drwlc/detr/augment.py
      - drwlc/detr/backbone.py
      - drwlc/detr/box_ops.py
      - drwlc/detr/checkpoint.py
      - drwlc/detr/config.py
      - drwlc/detr/criterion.py
      - drwlc/detr/data.py
      - drwlc/detr/inference.py
      - drwlc/detr/matcher.py
      - drwlc/detr/model.py
      - drwlc/detr/multiscale.py
      - drwlc/detr/pose.py
      - drwlc/detr/position_encoding.py
      - drwlc/detr/transformer.py
      - drwlc/evaluation/__init__.py
      - drwlc/evaluation/config.py
      - drwlc/evaluation/detect.py
      - drwlc/evaluation/detect_stage.py
      - drwlc/evaluation/detections.py
      - drwlc/evaluation/models.py
      - drwlc/evaluation/sets.py
      - drwlc/formats/__init__.py
      - drwlc/formats/bop.py
      - drwlc/formats/coco.py
      - drwlc/formats/ply.py
      - drwlc/formats/user_sets.py
      - drwlc/geometry/__init__.py
      - drwlc/geometry/boxes.py
      - drwlc/geometry/detection_pose.py
      - drwlc/geometry/intrinsics.py
      - drwlc/geometry/pose6d.py
      - drwlc/geometry/viewpoint.py
      - drwlc/sim/__init__.py
      - drwlc/sim/effects.py
      - drwlc/testsets/__init__.py
      - drwlc/testsets/rolled.py
      - drwlc/training/__init__.py
      - drwlc/training/blocks.py
      - drwlc/training/checkpoint.py
      - drwlc/training/dist.py
      - drwlc/training/schedule.py
      - drwlc/watch/__init__.py
      - drwlc/watch/folder.py
      - data/learn
      - data/check
      - data/paper_set
      - data/test
      - data/extra_sets
    params:
      - evaluate.sets
      - evaluate.extra_sets
      - evaluate.score_threshold
      - evaluate.top_k
      - evaluate.detection.tiles
      - evaluate.detection.min_object_px
      - evaluate.detection.input_object_px
      - evaluate.detection.redetect
      - evaluate.detection.batch_size
    outs:
    - data/detections
    - reports/detect/times.json:
        cache: false

  refine:  # the refined model's detections refined by render-and-compare, from its crop pose too
    cmd: >-
      python stages/refine.py --detections data/detections --nerf data/nerf --watch data/watch --test data/test --paper data/paper_set --extra data/extra_sets --crop-pose data/crop_pose/model.pt --out data/refined --times reports/refine/times.json
    deps:
      - stages/refine.py
      - drwlc/__init__.py
      - drwlc/core/__init__.py
      - drwlc/core/config.py
      - drwlc/core/errors.py
      - drwlc/core/forked.py
      - drwlc/core/io.py
      - drwlc/core/machine.py
      - drwlc/core/stage.py
      - drwlc/croppose/__init__.py
      - drwlc/croppose/config.py
      - drwlc/croppose/model.py
      - drwlc/croppose/pnp.py
      - drwlc/croppose/views.py
      - drwlc/detr/__init__.py
      - drwlc/detr/augment.py
      - drwlc/detr/backbone.py
      - drwlc/detr/box_ops.py
      - drwlc/detr/checkpoint.py
      - drwlc/detr/config.py
      - drwlc/detr/criterion.py
      - drwlc/detr/data.py
      - drwlc/detr/inference.py
      - drwlc/detr/matcher.py
      - drwlc/detr/model.py
      - drwlc/detr/multiscale.py
      - drwlc/detr/pose.py
      - drwlc/detr/position_encoding.py
      - drwlc/detr/transformer.py
      - drwlc/evaluation/__init__.py
      - drwlc/evaluation/config.py
      - drwlc/evaluation/detections.py
      - drwlc/evaluation/refine_sets.py
      - drwlc/evaluation/refine_stage.py
      - drwlc/evaluation/refined.py
      - drwlc/evaluation/sets.py
      - drwlc/formats/__init__.py
      - drwlc/formats/bop.py
      - drwlc/formats/coco.py
      - drwlc/formats/ply.py
      - drwlc/formats/user_sets.py
      - drwlc/geometry/__init__.py
      - drwlc/geometry/boxes.py
      - drwlc/geometry/detection_pose.py
      - drwlc/geometry/intrinsics.py
      - drwlc/geometry/pose6d.py
      - drwlc/geometry/viewpoint.py
      - drwlc/nerf/__init__.py
      - drwlc/nerf/artifact.py
      - drwlc/nerf/field.py
      - drwlc/nerf/march.py
      - drwlc/nerf/march_kernels.py
      - drwlc/nerf/numba_cache.py
      - drwlc/nerf/occupancy.py
      - drwlc/nerf/rays.py
      - drwlc/nerf/render.py
      - drwlc/nerf/sampling.py
      - drwlc/nerf/sh.py
      - drwlc/nerf/tree.py
      - drwlc/refine
      - drwlc/sim/__init__.py
      - drwlc/sim/effects.py
      - drwlc/testsets/__init__.py
      - drwlc/testsets/rolled.py
      - drwlc/training/__init__.py
      - drwlc/training/blocks.py
      - drwlc/training/checkpoint.py
      - drwlc/training/dist.py
      - drwlc/training/schedule.py
      - drwlc/watch/__init__.py
      - drwlc/watch/folder.py
      - data/detections
      - data/nerf
      - data/watch/watch.json
      - data/paper_set
      - data/test
      - data/extra_sets
      - data/crop_pose
    params:
      - evaluate.sets
      - evaluate.extra_sets
      - evaluate.refine_model
      - refine.rays
      - refine.blur
      - refine.iterations
      - refine.template_starts
      - refine.crop_start
      - refine.score
      - refine.refit_box
      - refine.subset
    outs:
    - data/refined
    - reports/refine/times.json:
        cache: false

  evaluate:  # the detections, crop poses and refinements scored; metrics, tables, figures
    cmd: >-
      python stages/evaluate.py --models learn=data/learn/model.pt,check=data/check/model.pt --detections data/detections --times reports/detect/times.json --refined data/refined --refine-times reports/refine/times.json --nerf data/nerf --watch data/watch --test data/test --paper data/paper_set --extra data/extra_sets --reports reports
    deps:
      - stages/evaluate.py
      - drwlc/__init__.py
      - drwlc/capture/__init__.py
      - drwlc/capture/config.py
      - drwlc/core/__init__.py
      - drwlc/core/config.py
      - drwlc/core/errors.py
      - drwlc/core/forked.py
      - drwlc/core/io.py
      - drwlc/core/machine.py
      - drwlc/core/stage.py
      - drwlc/detr/__init__.py
      - drwlc/detr/augment.py
      - drwlc/detr/backbone.py
      - drwlc/detr/box_ops.py
      - drwlc/detr/checkpoint.py
      - drwlc/detr/config.py
      - drwlc/detr/criterion.py
      - drwlc/detr/data.py
      - drwlc/detr/inference.py
      - drwlc/detr/matcher.py
      - drwlc/detr/model.py
      - drwlc/detr/multiscale.py
      - drwlc/detr/pose.py
      - drwlc/detr/position_encoding.py
      - drwlc/detr/transformer.py
      - drwlc/evaluation/__init__.py
      - drwlc/evaluation/bootstrap.py
      - drwlc/evaluation/config.py
      - drwlc/evaluation/detect.py
      - drwlc/evaluation/detections.py
      - drwlc/evaluation/figures.py
      - drwlc/evaluation/metrics.py
      - drwlc/evaluation/models.py
      - drwlc/evaluation/overlay.py
      - drwlc/evaluation/paper.py
      - drwlc/evaluation/refined.py
      - drwlc/evaluation/scoring.py
      - drwlc/evaluation/sets.py
      - drwlc/evaluation/stage.py
      - drwlc/evaluation/tables.py
      - drwlc/formats/__init__.py
      - drwlc/formats/bop.py
      - drwlc/formats/coco.py
      - drwlc/formats/ply.py
      - drwlc/formats/user_sets.py
      - drwlc/geometry
      - drwlc/nerf/__init__.py
      - drwlc/nerf/artifact.py
      - drwlc/nerf/field.py
      - drwlc/nerf/march.py
      - drwlc/nerf/march_kernels.py
      - drwlc/nerf/numba_cache.py
      - drwlc/nerf/occupancy.py
      - drwlc/nerf/rays.py
      - drwlc/nerf/render.py
      - drwlc/nerf/sampling.py
      - drwlc/nerf/sh.py
      - drwlc/nerf/tree.py
      - drwlc/refine/__init__.py
      - drwlc/refine/config.py
      - drwlc/refine/crop.py
      - drwlc/refine/loss.py
      - drwlc/refine/refiner.py
      - drwlc/refine/render.py
      - drwlc/refine/robust.py
      - drwlc/refine/templates.py
      - drwlc/sim/__init__.py
      - drwlc/sim/effects.py
      - drwlc/sim/simulator.py
      - drwlc/testsets/__init__.py
      - drwlc/testsets/rolled.py
      - drwlc/training/__init__.py
      - drwlc/training/blocks.py
      - drwlc/training/checkpoint.py
      - drwlc/training/dist.py
      - drwlc/training/schedule.py
      - drwlc/watch/__init__.py
      - drwlc/watch/folder.py
      - data/learn
      - data/check
      - data/detections
      - reports/detect/times.json
      - data/refined
      - reports/refine/times.json
      - data/nerf
      - data/watch/watch.json
      - data/paper_set
      - data/test
      - data/extra_sets
    params:
      - evaluate.sets
      - evaluate.extra_sets
      - evaluate.bootstrap
      - evaluate.figure_count
      - capture.symmetry
    outs:
    - reports/tables.md:
        cache: false
    - reports/evaluate/pr_curve.csv:
        cache: false
    - reports/evaluate/theta_error_hist.csv:
        cache: false
    - reports/evaluate/phi_error_hist.csv:
        cache: false
    - reports/evaluate/pose_errors.csv:
        cache: false
    - reports/evaluate/metrics.json:
        cache: false
    metrics:
      - reports/evaluate/headline:
          cache: false
    plots:
      - reports/evaluate/pr.png:
          cache: false
      - reports/evaluate/errors.png:
          cache: false
      - reports/evaluate/scenes.png:
          cache: false
      - reports/evaluate/refine.png:
          cache: false

# Plots of the evaluate tables (`dvc plots show`); columns are <model>_<set>.
plots:
  - precision_recall:
      template: linear
      x: recall
      y:
        reports/evaluate/pr_curve.csv: [learn_paper, learn_clean, learn_scenes, learn_shadows, learn_photos, learn_rooms_heldout, learn_photos_rolled, learn_rooms_heldout_rolled, learn_photos_scales, check_paper, check_clean, check_scenes, check_shadows, check_photos, check_rooms_heldout, check_photos_rolled, check_rooms_heldout_rolled, check_photos_scales]
      title: precision-recall at IoU 0.5
  - theta_error_histogram:
      template: linear
      x: error_deg
      y:
        reports/evaluate/theta_error_hist.csv: [learn_paper, learn_clean, learn_scenes, learn_shadows, learn_photos, learn_rooms_heldout, learn_photos_rolled, learn_rooms_heldout_rolled, learn_photos_scales, check_paper, check_clean, check_scenes, check_shadows, check_photos, check_rooms_heldout, check_photos_rolled, check_rooms_heldout_rolled, check_photos_scales, crop_clean, crop_scenes, crop_shadows, crop_photos, crop_rooms_heldout, crop_photos_rolled, crop_rooms_heldout_rolled, crop_photos_scales, refined_clean, refined_scenes, refined_shadows, refined_photos, refined_rooms_heldout, refined_photos_rolled, refined_rooms_heldout_rolled, refined_photos_scales]
      title: theta error histogram (deg, clipped at 20)
  - phi_error_histogram:
      template: linear
      x: error_deg
      y:
        reports/evaluate/phi_error_hist.csv: [learn_paper, learn_clean, learn_scenes, learn_shadows, learn_photos, learn_rooms_heldout, learn_photos_rolled, learn_rooms_heldout_rolled, learn_photos_scales, check_paper, check_clean, check_scenes, check_shadows, check_photos, check_rooms_heldout, check_photos_rolled, check_rooms_heldout_rolled, check_photos_scales, crop_clean, crop_scenes, crop_shadows, crop_photos, crop_rooms_heldout, crop_photos_rolled, crop_rooms_heldout_rolled, crop_photos_scales, refined_clean, refined_scenes, refined_shadows, refined_photos, refined_rooms_heldout, refined_photos_rolled, refined_rooms_heldout_rolled, refined_photos_scales]
      title: phi error histogram (deg, clipped at 10)
  - theta_error_vs_theta:
      template: scatter
      x: theta
      y:
        reports/evaluate/pose_errors.csv: theta_err
      title: theta error against theta
  - phi_error_vs_phi:
      template: scatter
      x: phi
      y:
        reports/evaluate/pose_errors.csv: phi_err
      title: phi error against phi
