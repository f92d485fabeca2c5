# Every knob of the pipeline, one section per stage. Change a value and `dvc repro`
# re-runs exactly the stages that declare it; `dvc exp run -S section.key=value` and
# `dvc params diff` compare them.

capture:
  # simulate: render the demo object with pybullet's CPU renderer (default);
  # folder: import a real capture from `folder` (nerfstudio / instant-ngp transforms.json,
  # images of any size and camera, the object's mask in the alpha channel or masks/), resampled
  # into the rig's size x size camera of fov_deg, the masked object on the white backdrop.
  source: simulate
  folder: data/capture_in
  object: racecar/racecar.urdf   # a URDF inside pybullet_data, or a path
  size: 128            # image width = height in pixels [16, 2048]
  fov_deg: 40.0        # horizontal field of view in degrees [5, 120]
  radius: 1.3          # rig radius (camera distance, scene units) [0.1, 100], or auto: sized to the object
  fill: 0.6            # radius auto: the bounding sphere's radius as a share of the image half-width (racecar: 1.31)
  symmetry: null       # null, n (n-fold about the object's up axis) or continuous: evaluate adds errors modulo it
  top_elevation: 90.0  # elevation of the 4-camera top ring, degrees [60, 90]
  light_direction: [0.6, 0.4, 1.0]  # fixed world direction toward the light
  heldout_views: 24    # exact renders at poses off the rig, for NeRF quality
  heldout_share: 0.15  # source folder: share of the frames kept out of training [0, 0.5], spread over the
                       # viewing sphere: nerf_fit's held-out report and the capture_heldout test sets (>= 20 frames)
  seed: 0
  effects:             # per-camera imperfections of a real capture
    exposure_jitter: 0.05      # gain drawn in 1 +- this
    white_balance_jitter: 0.03 # per-channel gain in 1 +- this
    noise_std: 0.012           # sensor noise std (fraction of full scale)
    blur_sigma: 0.5            # Gaussian blur in pixels

backgrounds:
  # simulate: random pybullet rooms without the object; folder: your photos (any size)
  source: simulate
  folder: data/backgrounds_in
  count: 240
  size: 160
  seed: 1
  effects:
    exposure_jitter: 0.1
    white_balance_jitter: 0.05
    noise_std: 0.012
    blur_sigma: 0.5

testsets:
  # Held-out sets from the true object with exact ground truth; their random streams
  # are disjoint from every training stream (drwlc.rig.rng_for).
  clean_count: 500
  scenes_count: 300
  shadows_count: 200         # harsh light: cast shadows, grazing light, patterned floors, the object anywhere
  # scenes and shadows share their generator with Checking's backgrounds (in-house); these two share
  # nothing with any training input (drwlc/scenes.py: the assets split):
  photos_count: 200          # the object on scikit-image's photographs (evaluation only), occluded in some
  rooms_heldout_count: 200   # rooms of the evaluation assets: other meshes, textures, lights, camera effects
  simulated: auto            # auto: simulated sets for capture.source simulate only; true: capture.object IS the captured object
  size: 128
  gamma_range: [0.85, 1.15]  # camera distance relative to the rig radius (data/rig/transforms.json)
  min_visible: 0.4           # scenes: least visible share of the object when occluded
  seed: 1000
  bop: true                  # also BOP layout (<set>/bop: scene_gt, scene_camera, targets) and models/ in mm
  workers: 2                 # processes drawing the sets side by side (the same bytes at any count)
  effects:
    exposure_jitter: 0.08
    white_balance_jitter: 0.04
    noise_std: 0.012
    blur_sigma: 0.5

nerf_fit:
  # E-NeRF fitted to the rig capture, baked into a NerfTree (drwlc/nerf/config.py has the ranges).
  seed: 0
  device: cpu                # auto | cpu | cuda (this build fits on the CPU)
  threads: 1                 # torch threads: the fit took 229 s at 2, 267 s at 1 in fresh clones' runs, but its other floating-point order moved every model downstream (check photos AP50 0.780 -> 0.717, docs/experiments.md); beside a busy neighbour 2 are 3.5-6x slower
  min_frames: 8              # fewer rig frames is an error
  centre_tolerance: 0.1      # optical axes may miss the common centre by this x camera distance
  aabb: auto                 # auto (silhouette visual hull) or [[xmin, ymin, zmin], [xmax, ymax, zmax]]
  aabb_margin: 0.02          # around the hull's box; this and near in units of a 1.3 rig radius (x rig radius / 1.3)
  hull: true                 # occupancy restricted to the silhouettes' visual hull
  hull_threshold: 0.08       # colour distance from the backdrop that counts as foreground
  hull_dilate_px: 2          # silhouettes grown by this many pixels
  hull_min_background_views: 3  # a voxel is empty once this many views see backdrop through it
  grid_levels: [16, 32, 64, 128]  # the field's dense feature grids (cells on the longest axis)
  grid_features: 4           # features a grid level
  hidden: 64                 # MLP width
  coarse_res: 64             # occupancy grid = NerfTree coarse voxels on the longest axis
  coarse_step: 1.0           # coarse sample step, in coarse voxels
  pivot_threshold: 0.001     # coarse weight that makes an interval a pivot
  fine_per_pivot: 4          # fine samples in each pivot interval
  pivot_dilate: 1            # neighbouring intervals refined on each side of a pivot
  max_pivots: 3              # heaviest pivots kept a ray (0: all)
  near: 0.05                 # nothing rendered nearer than this to a camera (x rig radius / 1.3)
  occupancy_momentum: 0.95   # occupancy density <- max(momentum * old, network)
  occupancy_threshold: 0.01  # opacity of one coarse step that marks a voxel occupied
  occupancy_interval: 16     # training steps between occupancy updates
  bounds_every: 4            # occupancy updates between refreshes of the rays' depth bounds
  steps: 1000
  batch_rays: 4096
  lr_grid: 0.03
  lr_mlp: 0.01
  lr_min_ratio: 0.1          # final learning rate as a fraction of the initial one (exponential decay)
  appearance: true           # per-camera colour gains (exposure / white balance)
  log_every: 25              # steps between curve points (dvclive) and progress updates
  checkpoint_every: 200      # steps between resumable checkpoints (in .cache/nerf_fit, removed on success)
  tree_subdiv: 3             # NerfTree fine voxels per coarse voxel along each axis
  tree_visibility: 0.001     # coarse voxels no rig view weighs above this are not baked
  report_batch: 8            # views a render call in the held-out report
  figure_count: 6            # held-out views in reports/nerf_fit/heldout.png (0: neither it nor relit.png)

watch:
  # loop: theta_step x phi_step grid (the paper's loops); helix: one spiral; random: uniform draws
  strategy: loop
  theta_step: 2              # degrees between views in azimuth; 2 / 5: the paper's Table 2 setting, 3420 views
  phi_step: 5                # degrees between loops in elevation; against 10 / 30 (144 views), learn clean mAP 0.849 -> 0.896, theta median 1.48 -> 1.17 at 1500 steps (docs/experiments.md)
  gamma: null                # camera distance; null: the rig radius (data/rig/transforms.json)
  fov_deg: null              # null: the rig's field of view
  size: 128
  batch_size: 8              # views a renderer call
  random_distribution: angles  # random strategy: uniform in (theta, phi) (angles) or on the sphere
  seed: 0
  threads: 1                 # torch threads while rendering

label_boxes:
  # The paper's morphology (Eqs. 3, 4): occupied region by T_occ, the object by T_single,
  # a box kept when its rectangularity passes T_rect.
  T_occ: 0.95
  T_occ_mode: ratio          # ratio: T x max gray; absolute: T in [0, 255]
  blur_kernel: 5
  blur_sigma: 0.0
  T_single: 0.9
  T_single_mode: ratio
  T_rect: 0.75
  close_kernel: 3
  close_kernel_step: 2
  close_kernel_max: 15
  close_kernel_shape: rect
  audit: true                # compare the boxes with the true object's (simulated capture only)
  audit_object: null
  figure_count: 15

learn:
  # DETR-DR trained on the labelled watch renders (drwlc/detr/config.py has the ranges).
  seed: 0
  device: auto
  nproc: 1                   # processes (torchrun) for distributed training
  threads: 1                 # torch threads a process: 2 were 1.26-1.33x a step in benchmarks/threads.py, 1.01x over a whole learn (382.6 s against 377.7), 3.5-6x slower beside a busy neighbour
  model:
    input_size: 64           # network input (px, a multiple of the stride); renders are letterboxed to it
    channels: [32, 64, 128]  # backbone stage widths; 3 stages: stride 8, an 8 x 8 feature map at 64 px
    d_model: 128
    nhead: 8
    enc_layers: 2
    dec_layers: 2
    ffn_dim: 512
    dropout: 0.0             # 0.1 cost 15% of a step (CPU) and measured no better
    num_queries: 4
    num_classes: 1
    gamma_ref: null          # reference distance of the pose code; null: the labels' median gamma (the rig radius)
    pose_head: regress       # regress: the paper's regression; bins: theta / phi classified over bins plus a within-bin offset, top-K hypotheses (drwlc/detr/pose_bins.py). Racecar, learn alone, 600 steps, clean: regress mAP 0.720, theta median 5.2, top-5 recall 0.71; bins (logit scale 10) 0.575, 7.9, 0.94 (with check: pose_loss iou+code trains the bins)
    theta_bins: 36           # circular theta bins of the bins head (a divisor of 360: 10 degree bins)
    phi_bins: 9              # phi bins over [0, 90] of the bins head (a divisor of 90: 10 degree bins)
    bin_sigma: 1.0           # soft labels: Gaussian width in bins, 0.05-10 (theta wraps: 355 and 5 are neighbours)
    bin_logit_scale: 10.0    # factor on the bins head's logits, 0.01-1000: at 1 the racecar's theta median was 47.6 deg after 600 steps, at 10 7.9
    bin_feature_grad: 0.3    # scale of the bins head's gradient into the shared layers, 0-1 (null: 1 / bin_logit_scale). Racecar, learn alone, 600 steps, clean mAP / theta median / top-5 recall: 1.0 0.575 / 7.95 / 0.94, 0.6 0.663 / 29.7 / 0.88, 0.3 0.815 / 7.69 / 0.94, 0.1 0.888 / 97.6 / 0.46
    hypotheses: 5            # top-K viewpoints each detection carries (1 to theta_bins x phi_bins; regress: always 1)
  steps: 1500                # optimizer steps, when epochs is null
  epochs: null               # passes over the watch renders instead: steps = ceil(epochs x views / batch_size)
  batch_size: 32
  lr: 0.0005
  lr_min_ratio: 0.05
  warmup_steps: 50
  weight_decay: 0.0001
  grad_clip: 0.1
  loss:
    ce: 1.0
    bbox: 5.0
    giou: 2.0
    theta: 5.0
    phi: 5.0
    gamma: 2.0
    eos_coef: 0.1
    aux: true
    pose_feature_grad: 0.1     # scale of the pose gradient into the shared layers (the pose head's own at full rate) until the gate opens; 1.0 all run: the kuka's detector never took off (docs/experiments.md)
    pose_feature_grad_ramp: 0.2  # share of the steps over which that scale then rises linearly to 1 (0 and no gate: held all run)
    pose_feature_grad_gate: 0.3  # class loss (logged window mean) under which the ramp starts (0: no gate, it starts at step 0); against 1.0 / 0 / 0: kuka learn mAP 0 to 0.79, racecar at 144 views 0.849 to 0.868, theta median 1.48 to 1.36, at 3420 views mAP 0.896 both, theta median 1.17 to 1.43 (docs/experiments.md)
  matcher:                   # costs of the Hungarian matching of queries to objects
    cost_class: 1.0
    cost_bbox: 5.0
    cost_giou: 2.0
  augment:
    enabled: true
    scale: [0.75, 1.33]      # zoom, log-uniform
    shift: 0.25              # fraction of the image
    background: true         # random background colour
    white_prob: 0.3          # chance of keeping the white backdrop
    min_visible: 0.5
    render_background: [1.0, 1.0, 1.0]
    effects:                 # a camera's look on the clean NeRF renders, at the 64 px input
      exposure_jitter: 0.08
      white_balance_jitter: 0.04
      noise_std: 0.008
      blur_sigma: 0.3
  checkpoint_every: 250      # steps between resumable checkpoints (in .cache/learn, removed on success)
  log_every: 10
  num_workers: 0
  prefetch: true             # the next step's batch decoded and augmented on a second thread while this one trains (the same batches)

check:
  seed: 0
  device: auto
  threads: 1                 # torch threads: 2 spin and crawl when the cores are shared, and did not shorten make run (docs/experiments.md)
  prefetch: true             # the next step's renders and composites drawn on a second thread while this one trains (the same batches)
  steps: 800
  R: 2000                    # random NerfTree viewpoints rendered over the run (the paper: 5000)
  pool_size: 64
  render_batch: 16
  render_size: null          # null: the watch renders' size
  fov_deg: null              # null: the watch renders' field of view
  gamma_range: [0.85, 1.15]  # distances drawn in this range x the rig radius
  pose_batch: 16             # clean renders a step: pose branches (and detection, with render_detection)
  composite_batch: 16        # composites a step: detection branches (and pose, with composite_pose)
  pose_augment: true
  lr: 0.0003                 # 1e-4 measured: scenes AP50 0.53 (0.86 now)
  shared_lr_scale: 0.5       # lr multiplier of the shared features (backbone, transformer); 1.0: clean theta mean 4.15, 0.3: scenes AP50 0.80
  pose_lr_scale: 1.0         # lr multiplier of the pose head
  lr_min_ratio: 0.1
  warmup_steps: 20
  weight_decay: 0.0001
  grad_clip: 0.1
  pose_loss: iou             # iou (the paper's Eq. 5), code (learn's pose loss of the model's head: L1 of the code; with learn.model.pose_head bins the cross-entropy on the rendered view's bins) or iou+code (use with bins: Eq. 5 on the decoded pose reaches only the offsets)
  loss:                      # weights of the terms (drwlc/check/criterion.py)
    iou: 2.0
    code: 2.0
    gamma: 2.0
    ce: 1.0
    giou: 2.0
    bbox: 0.0
    eos_coef: 0.1
    phi_offset: 0.0          # degrees added to both elevations in Eq. 5 (0: the paper's)
  render_detection: true     # clean renders train detection too (false: the paper, composites only)
  composite_pose: true       # composites train the pose branches too (false: the paper, renders only)
  checkpoint_every: 100      # steps between resumable checkpoints (in .cache/check, removed on success)
  log_every: 10
  composite:
    mask: morphology         # morphology AND Rect (the paper) or alpha
    T_single: 0.9
    close_kernel: 3
    objects: [1, 3]          # pasted objects a composite [min, max]
    scale: [0.6, 1.4]        # pasted size relative to the render
    min_visible: 0.3
    min_pixels: 12
    background_scale_min: 0.4
    camera_effects: true     # learn.augment.effects on each composite (the pasted render is clean)
    border: 0.33             # share of a pasted object that may lie outside the image, a side
    # What a real room does to the object (0: off): directional light across it, colour cast,
    # gamma, exposure; chances of a cast shadow, an occluder, look-alike negatives.
    light: 0.0
    colour_cast: 0.0
    gamma: 0.0
    exposure: 0.0
    shadow: 0.0
    occluder: 0.0
    distractors: 0.0
    # Domain randomisation (drwlc/textures.py, 0: off): the chance a background is procedural
    # [0, 1] and the kinds drawn; chances of a background turned (upside down, 90 deg) and the
    # strength of its colour jitter [0, 1]; chances of the object's edge feathered, defocused or
    # motion-blurred, blur_px their strength (px) [0.1, 50]; camera noise std over the composite
    # [0, 0.5]; chance an occluder is a procedural patch; chance of 1-4 procedural shapes as
    # negatives; the least short side of a background image (px) [1, 4096].
    # Off: measured all on (procedural 0.5, turn 0.2, jitter 0.3, feather 0.25, defocus 0.15, motion
    # 0.1, blur_px 1.5, noise 0.03, occluder 0.3 half procedural, shapes 0.5, distractors 0.3) the
    # same learn model gave clean mAP 0.882 -> 0.839, photos-like AP50 0.876 -> 0.853 (issue 27).
    procedural: 0.0
    textures: [noise, stripes, checkers, gradient, polygons, colour]
    background_turn: 0.0
    background_jitter: 0.0
    feather: 0.0
    defocus: 0.0
    motion_blur: 0.0
    blur_px: 2.0
    noise: 0.0
    occluder_texture: 0.0
    shapes: 0.0
    min_background_px: 16

evaluate:
  paper_count: 300           # NerfTree views of the paper protocol (the paper: 1800 and 5400)
  paper_seed: 5000
  sets: [paper, clean, scenes, shadows, photos, rooms_heldout, capture_heldout, capture_composite]  # those data/test has
  batch_size: 32
  score_threshold: 0.05
  top_k: 1                   # one object to find: the best query an image (as `drwlc detect`)
  figure_count: 12
  threads: 1                 # torch threads: a second one spins when the cores are shared
  extra_sets: all            # your own test images: all, or a list of folder names under data/extra_sets (COCO or BOP; docs/your-object.md)
  refine_model: check        # the model refined by render-and-compare into `refined` (null: none)

refine:
  # Render-and-compare refinement of a detection's 6-DoF pose through the NerfTree
  # (drwlc/refine/): coarse to fine, a level a list entry.
  rays: [300, 1600, 4000]    # at most this many of the crop's own pixels a level
  blur: [1.5, 1.0, 0.5]      # image and render compared blurred by this many of those pixels
  iterations: [6, 5, 2]      # Levenberg-Marquardt steps a level
  alternative_iterations: 4  # first-level steps of the starts other than the detection's
  finalist_margin: 0.02      # the best other start goes on to the finer levels if within this of the detection's score
  finalists: 1               # other starts (best first-level scores) that go on to the finer levels, 0-16
  switch_margin: 0.02        # at the end another start replaces the detection's only if its score is higher by this, in [0, 1] (0.05: rooms_heldout refined theta mean 29.27 against 26.43, benchmarks/refine_choice.py)
  margin: 0.25               # the crop: the detection box grown by this share of its size a side
  damping: 0.01              # Levenberg-Marquardt's initial damping (its step size)
  align_box: true            # first move and scale each start so its silhouette fills the box
  flip_start: false          # also start from theta + 180 (front / back look-alikes; the template starts find those where the crop says so)
  pole_start_above: 60.0     # also start from the top view when phi is above this
  query_starts: 0            # the detector's next queries tried as starts
  hypothesis_starts: 2       # the detection's next top-K hypotheses (bins head) tried as starts, 0-99
  template_starts: 3         # viewpoints of the template match (the crop against NerfTree renders of a grid, drwlc/refine/templates.py) tried as starts, 0-32 (a1, a learn model whose theta is at chance: refined clean theta median 47.3 -> 7.1 deg; 2: a1 scenes 105 deg, 3: 35.5)
  template_step: [10.0, 10.0]  # the template grid: theta and phi steps in degrees
  template_size: 32          # templates' side in px, 8-128
  template_separation: 20.0  # degrees of viewing direction between template starts and from the detection's
  template_box_scales: [0.87, 1.0, 1.15]  # the match also about the detection's box scaled by each (a loose box in clutter: [1.0] only, rooms_heldout template top-5 recall 0.69, 0.78 with these and the shift), 0.5-2
  template_box_shift: 0.1    # ... and shifted by this share of its larger side left, right, up and down, 0-0.5
  template_box_start: true   # a template start placed (and aligned, align_box) on the box it matched best, not the detection's
  w_colour: 1.0              # colour, per-channel gain and offset fitted each step
  w_gradient: 1.0            # image gradients (edges, texture)
  roll_prior: 0.1            # weight of the prior that the view is not rolled (per rad^2): near the top view roll and theta look alike
  roll_prior_last_power: 8.0 # on the last level the prior's weight x pole closeness (sin^2 phi) to this power: held near the top view only (0: as on the other levels; docs/experiments.md)
  huber: 1.0                 # the M-estimator's scale with robust_scale 0 (huber: residuals beyond this count linearly), in [1e-6, 10]
  score: robust              # the score that picks starts and keeps a refinement: ncc (raw colour) or robust (region + edges)
  score_edge_share: 0.5      # robust score: the edge-orientation agreement's share (the rest: region agreement), in [0, 1]
  min_gain: 0.0              # keep the refined pose only if its score beats the start's by this
  refit_box: true            # a kept refined pose's box is its NerfTree silhouette's (the detector's stays as detector_bbox): refined mAP +0.11-0.17 a set, shadows AP50 -0.04 (docs/experiments.md)
  subset: 0                  # refine only the first this many images a set (0: all)
  workers: 2                 # processes refining a set's images side by side (the same results at any count)
