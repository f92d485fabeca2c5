# What each stage computes, a section a stage: change a value and `dvc repro` re-runs exactly the
# stages that declare it (`dvc exp run -S section.key=value`, `dvc params diff`). Written from the
# config dataclasses, each setting's one declaration (`drwlc params --write` keeps your values);
# ranges are checked. Machine settings (workers, prefetch) are not here: drwlc/core/machine.py.

capture:
  # The object's views on the rig: the demo object simulated, a real capture imported from a folder, or photos
  # alone (poses by structure from motion, masks from the geometry).
  source: simulate  # simulate: the demo object in pybullet's CPU renderer; folder: a real capture in folder (transforms.json); photos: images alone in folder (docs/your-object.md)
  folder: data/capture_in  # the capture's folder (source folder or photos)
  object: racecar/racecar.urdf  # simulate: a URDF inside pybullet_data, or a path
  size: 128  # rig image width = height, px [16, 2048]
  fov_deg: 40.0  # rig camera's horizontal field of view, degrees [5, 120]
  radius: 1.3  # rig radius (camera distance, scene units) in [0.1, 100], or auto: sized to the object by fill (`rig_radius`)
  fill: 0.6  # radius auto: the object's bounding sphere as a share of the image half-width [0.05, 1]
  symmetry: null  # null, n (n-fold about the object's up axis) or continuous: theta also scored modulo it
  heldout_views: 24  # simulate: exact renders off the rig for the NeRF's held-out quality [1, 10000]
  heldout_share: 0.15  # folder: share of the frames kept out of training (spread over the viewing sphere), the capture_heldout test sets [0, 0.5]
  seed: 0  # seed of the simulated rig's random streams (>= 0)
  effects: {exposure_jitter: 0.05, white_balance_jitter: 0.03, noise_std: 0.012, blur_sigma: 0.5}  # simulate: a real capture's per-camera imperfections
  orient: auto  # folder / photos: auto: up, azimuth, centre and scale from the cameras; given: the capture's own axes and units, only the centre moved (folder only)
  scale: null  # null: median camera distance -> the rig radius; > 0: metres a unit of the capture's poses
  masks: auto  # auto: masks/ or alpha, else geometry (photos) or white (folder); white: the backdrop is white; geometry: cut from structure from motion's points (photos)
  sfm: {camera_model: SIMPLE_RADIAL, min_registered: 20}  # photos: structure from motion (pycolmap)

backgrounds:
  # Object-free photographs of rooms, Checking's composites' backgrounds: simulated rooms of the training
  # assets, or your own photos (never the evaluation-only packaged photographs).
  source: simulate  # simulate: random pybullet rooms without the object; folder: your photos (any size)
  folder: data/backgrounds_in  # folder: the photos
  count: 240  # simulate: images [1, 100000]
  size: 160  # simulate: image side, px [16, 2048]
  seed: 1  # seed of the rooms' random streams (>= 0)
  effects: {exposure_jitter: 0.1, white_balance_jitter: 0.05, noise_std: 0.012, blur_sigma: 0.5}  # simulate: camera imperfections on each room

testsets:
  # The test sets of the true object with exact ground truth, on random streams no training input draws from.
  # scenes and shadows share their generator with Checking's backgrounds (in-house); photos, rooms_heldout and
  # photos_scales share no source with any training input.
  clean_count: 500  # the object alone on white [1, 100000]
  scenes_count: 300  # cluttered rooms [1, 100000]
  shadows_count: 200  # harsh light, patterned floors, the object anywhere (0: none) [0, 100000]
  photos_count: 200  # the object on scikit-image's photographs, evaluation only (0: none) [0, 100000]
  rooms_heldout_count: 200  # rooms of the evaluation assets (0: none) [0, 100000]
  photos_scales_count: 200  # the object at any distance and place in 640x480 / 320x240 photographs (0: none) [0, 100000]
  simulated: auto  # auto: simulated sets for a simulated capture only; true: capture.object is the captured object
  size: 128  # image side of the square sets, px [16, 2048]
  seed: 1000  # seed of the sets' random streams (>= 0)
  bop: true  # also each set in BOP layout (<set>/bop) and the object's model (models/, mm)

nerf_fit:
  # E-NeRF fitted to the rig capture (valid and pivotal sampling), baked into a NerfTree. Lengths are in units
  # of the reference 1.3 rig radius (scaled by rig radius / 1.3).
  seed: 0  # seed of the fit's initialisation and ray batches (>= 0)
  device: cpu  # auto | cpu | cuda (this build fits on the CPU)
  aabb: auto  # auto (the silhouettes' visual hull) or [[xmin, ymin, zmin], [xmax, ymax, zmax]]
  hull: true  # occupancy restricted to the visual hull
  grid_levels: [16, 32, 64, 128]  # the field's dense feature grids, cells on the longest axis [2, 2048]
  grid_features: 4  # features a grid level [1, 64]
  hidden: 64  # MLP width [4, 1024]
  coarse_res: 64  # occupancy grid (the NerfTree's coarse voxels), cells on the longest axis [4, 1024]
  occupancy_interval: 16  # training steps between occupancy updates (>= 1)
  steps: 1000  # optimizer steps (>= 0)
  batch_rays: 4096  # rays a step (>= 16)
  lr_grid: 0.03  # the feature grids' learning rate [0, 10]
  lr_mlp: 0.01  # the MLP's learning rate [0, 10]
  appearance: true  # per-camera colour gains (exposure, white balance)
  log_every: 25  # steps between curve points and progress updates (>= 1)
  checkpoint_every: 200  # steps between resumable checkpoints (.cache/nerf_fit, removed on success) (>= 1)
  report_batch: 8  # views a render call in the held-out report [1, 1024]
  figure_count: 6  # views in reports/nerf_fit/heldout.png (0: neither it nor relit.png) [0, 1000]

watch:
  # Watching: the viewpoints a strategy picks (the paper's loops by default), rendered by the NerfTree.
  strategy: loop  # loop: theta x phi grid (the paper's loops); helix: one spiral; random: uniform draws
  theta_step: 2  # degrees between views in azimuth (divides 360); 2 and 5: the paper's Table 2, 3420 views
  phi_step: 5  # degrees between loops in elevation (divides 90)
  gamma: null  # camera distance, scene units; null: the rig radius (>= 1e-06)
  fov_deg: null  # the renders' field of view, degrees; null: the rig's [0.001, 179.999]
  size: 128  # render side, px [8, 4096]
  batch_size: 8  # views a renderer call (>= 1)
  random_distribution: angles  # random: uniform in (theta, phi) (angles) or over the hemisphere (sphere)
  seed: 0  # random: seed of the draws (>= 0)

label_boxes:
  # The paper's morphology (Eqs. 3, 4): the occupied region by T_occ, the object by T_single, a box kept when
  # its share inside the occupied region passes T_rect; then the audit and the figure.
  T_occ: 0.95  # the occupied region: gray below T_occ (ratio: x the image's maximum gray, (0, 1]; absolute: a gray level, (0, 255])
  T_occ_mode: ratio  # ratio | absolute
  T_single: 0.9  # the object in one image: as T_occ
  T_single_mode: ratio  # ratio | absolute
  T_rect: 0.75  # a box is kept when this share of it lies inside the occupied region, (0, 1)
  blur_kernel: 5  # Eq. 3's Gaussian filter, px, odd (1: none)
  close_kernel: 3  # Eq. 4's first close kernel, px, odd (1: no close)
  close_kernel_max: 15  # largest kernel tried before the image is rejected, px
  audit: true  # compare the boxes with the true object's (simulated capture only)
  audit_object: null  # the true object's URDF (a real capture of it); null: capture.object
  figure_count: 15  # renders in reports/label_boxes/labelled.png [1, 200]

learn:
  # Learning: DETR-DR trained on the labelled watch renders.
  seed: 0  # seed of the initialisation, batches and augmentation (>= 0)
  device: auto  # auto | cpu | cuda
  nproc: 2  # processes (torchrun): both cores, 1.27x a step (docs/experiments.md) [1, 256]
  model:  # DETR-DR's architecture
    input_size: 64  # network input, px (a multiple of the stride); images are letterboxed to it [16, 4096]
    channels: [32, 64, 128]  # backbone stage widths (3 stages: stride 8) (>= 1)
    d_model: 128  # transformer width (>= 4)
    nhead: 8  # attention heads (>= 1)
    enc_layers: 2  # encoder layers (>= 0)
    dec_layers: 2  # decoder layers (>= 1)
    ffn_dim: 512  # feed-forward width (>= 1)
    dropout: 0.0  # dropout in the transformer, [0, 1) [0, 0.9]
    num_queries: 4  # object queries (one object an image: few) (>= 1)
    gamma_ref: null  # the pose code's reference distance; null: the labels' median gamma (>= 1e-06)
  steps: 1500  # optimizer steps, when epochs is null (>= 1)
  epochs: null  # passes over the renders instead: steps = ceil(epochs x views / batch_size) (>= 1e-06)
  batch_size: 32  # global batch, split across processes (>= 1)
  lr: 0.0005  # AdamW's peak learning rate (>= 0)
  lr_min_ratio: 0.05  # final learning rate as a share of lr (cosine) [0, 1]
  warmup_steps: 50  # linear warm-up steps (>= 0)
  weight_decay: 0.0001  # AdamW's weight decay (>= 0)
  grad_clip: 0.1  # gradient norm (0: none) (>= 0)
  loss: {ce: 1.0, bbox: 5.0, giou: 2.0, theta: 5.0, phi: 5.0, gamma: 2.0, eos_coef: 0.1, aux: true}  # weights of the loss terms
  matcher: {cost_class: 1.0, cost_bbox: 5.0, cost_giou: 2.0}  # costs of matching queries to objects
  augment:  # the paper's augmentation of the renders and a camera's look
    enabled: true  # augment the renders (false: the renders as watched)
    scale: [0.75, 1.33]  # zoom range, log-uniform [0.1, 10]
    shift: 0.25  # shift, share of the image [0, 1]
    background: true  # random background colour
    white_prob: 0.3  # chance of keeping the white backdrop [0, 1]
    min_visible: 0.5  # least share of the object left in the frame [0, 1]
    effects: {exposure_jitter: 0.08, white_balance_jitter: 0.04, noise_std: 0.008, blur_sigma: 0.3}  # a camera's look on the result, at the output resolution (all 0: none)
  checkpoint_every: 250  # steps between resumable checkpoints (.cache/learn, removed on success) (>= 1)
  log_every: 10  # steps between curve points (>= 1)

check:
  # Checking: DETR-DR fine-tuned with the frozen NerfTree (clean renders train pose) and the backgrounds
  # (composites train detection).
  seed: 0  # seed of the viewpoints, batches and composites (>= 0)
  device: auto  # auto | cpu | cuda
  steps: 800  # optimizer steps (>= 1)
  R: 2000  # random NerfTree viewpoints rendered over the run (the paper: 5000) (>= 1)
  pool_size: 64  # renders held at once [1, 100000]
  render_batch: 16  # views a render call [1, 4096]
  render_size: null  # render side, px; null: the watch renders' [16, 4096]
  fov_deg: null  # field of view, degrees; null: the watch renders' [1, 179]
  gamma_range: [0.85, 1.15]  # render distances, share of the rig radius [0.05, 100]
  pose_batch: 16  # clean renders a step (pose, and detection with render_detection) [0, 4096]
  composite_batch: 16  # composites a step (detection, and pose with composite_pose) [0, 4096]
  pose_augment: true  # learn's augmentation on the clean renders
  lr: 0.0003  # AdamW's peak learning rate (>= 0)
  lr_min_ratio: 0.1  # final learning rate as a share of lr (cosine) [0, 1]
  warmup_steps: 20  # linear warm-up steps (>= 0)
  weight_decay: 0.0001  # AdamW's weight decay (>= 0)
  grad_clip: 0.1  # gradient norm (0: none) (>= 0)
  loss: {iou: 2.0, gamma: 2.0, ce: 1.0, giou: 2.0, bbox: 0.0, eos_coef: 0.1}  # weights of the loss terms
  render_detection: true  # clean renders train detection too (false: the paper, composites only)
  composite_pose: true  # composites train pose too (false: the paper, renders only)
  checkpoint_every: 100  # steps between resumable checkpoints (.cache/check) (>= 1)
  log_every: 10  # steps between curve points (>= 1)
  composite:  # the composites
    mask: morphology  # the cut-out: morphology AND Rect (the paper) or alpha
    objects: [1, 3]  # pasted objects a composite [min, max] [1, 100]
    empty: 0.2  # chance a composite has no object: a negative [0, 1]
    aspect: 0.3  # chance a composite is cut to an aspect in [1/2, 2] and letterboxed on white [0, 1]
    scale: [0.4, 1.8]  # pasted size, share of the render (log-uniform) [0.001, 100]
    min_visible: 0.3  # least visible share of a pasted object to keep its label [0, 1]
    camera_effects: true  # learn.augment.effects on each composite
    border: 0.33  # share of a pasted object that may lie outside the image, a side [0, 0.9]

crop_pose:
  # The crop pose model (`drwlc.croppose`): CoordNet from a detection's crop to the visible mask and dense
  # object coordinates, trained on NerfTree renders; PnP-RANSAC on its output gives R, t with roll.
  seed: 0  # seed of the training crops, their composites and the initialisation (>= 0)
  size: 64  # the crop's side, px (the output grid is half); a multiple of 2^len(channels) [16, 256]
  margin: 0.15  # the crop: the box's larger side grown by this share on each side [0, 1]
  channels: [16, 32, 64, 128]  # CoordNet's widths, a resolution halving each [4, 512]
  views: 4000  # NerfTree crops rendered for training (>= 16)
  render_batch: 200  # crops a renderer call [1, 10000]
  gamma_range: [0.7, 3.0]  # camera distance, share of the rig radius (log-uniform) [0.05, 100]
  roll_deg: 45.0  # camera roll in +- this, degrees [0, 180]
  fov_range: [40.0, 75.0]  # the image's horizontal field of view, degrees [1, 150]
  steps: 1500  # optimizer steps (>= 1)
  batch_size: 32  # crops a step [1, 4096]
  lr: 0.002  # AdamW's peak learning rate [0, 1]
  warmup_steps: 50  # linear warm-up steps (>= 0)
  heldout: 200  # synthetic held-out crops the stage's metrics are measured on [0, 100000]
  log_every: 25  # steps between curve points (>= 1)

evaluate:
  # The evaluation: the paper's protocol and the test sets, every model detected on each (paper_set, detect),
  # the refined pose (refine), scored (evaluate).
  paper_count: 300  # NerfTree views of the paper protocol (the paper: 1800 and 5400) (>= 0)
  sets: [paper, clean, scenes, shadows, photos, rooms_heldout, photos_rolled, rooms_heldout_rolled, photos_scales, capture_heldout, capture_composite]  # which of SETS, those the testsets stage made
  score_threshold: 0.05  # detections scored below this are dropped [0, 1]
  top_k: 1  # detections kept an image: one object to find [1, 1000]
  figure_count: 12  # images in reports/evaluate/scenes.png [1, 200]
  bootstrap: 1000  # resamples of a set's images: each headline number's 95% interval (0: none) (>= 0)
  refine_model: check  # the model refined by render-and-compare into `refined` (null: none)
  extra_sets: all  # your own test images: all, or folder names under data/extra_sets (COCO or BOP)
  detection:  # an image of any size: the whole of it, then tiles, merged (drwlc/detr/multiscale.py)
    tiles: true  # the tiled levels (false: the whole image only)
    min_object_px: 24.0  # the smallest object to find: its box's longer side, px [2, 4096]
    input_object_px: 12.0  # ... and the least it must span at the network input, px [2, 1024]
    redetect: true  # each kept detection detected again in a crop that frames it
    batch_size: 64  # windows a forward pass [1, 4096]

refine:
  # Render-and-compare refinement of a detection's 6-DoF pose through the NerfTree, coarse to fine (a level a
  # list entry), from the detection's, the crop pose model's and the template match's starts (the refine
  # stage).
  rays: [300, 1600, 4000]  # at most this many of the crop's pixels a level [16, 100000]
  blur: [1.5, 1.0, 0.5]  # image and render compared blurred by this many of those pixels [0, 20]
  iterations: [6, 5, 2]  # Levenberg-Marquardt steps a level [0, 200]
  template_starts: 3  # viewpoints of the template match (the crop against NerfTree renders) tried [0, 32]
  crop_start: first  # the crop pose model's PnP pose as a start: first (the detection's role), extra or none
  score: robust  # the score that picks starts and keeps a refinement: robust or ncc (raw colour)
  refit_box: true  # a kept refined pose's box is its NerfTree silhouette's (the detector's: detector_bbox)
  subset: 100  # refine only the first this many images a set (0: all); the intervals say its cost (>= 0)
