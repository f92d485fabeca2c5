# Every knob of the pipeline, a section a stage. Change a value and `dvc repro` re-runs exactly the stages
# that declare it; `dvc exp run -S section.key=value` and `dvc params diff` compare runs. Ranges are checked
# (a value outside one is a one-line error); what each setting measured is in docs/experiments.md.

capture:
  # simulate: the demo object rendered by pybullet's CPU renderer; folder: a real capture in `folder`
  # (transforms.json, images of any size and camera, masks in the alpha channel or masks/); photos: images
  # alone in `folder` (or its images/), poses by structure from motion, masks cut from the geometry
  # (docs/your-object.md)
  source: simulate
  folder: data/capture_in
  object: racecar/racecar.urdf   # a URDF inside pybullet_data, or a path
  size: 128            # rig image width = height, px [16, 2048]
  fov_deg: 40.0        # rig camera's horizontal field of view, degrees [5, 120]
  radius: 1.3          # rig radius (camera distance, scene units) [0.1, 100], or auto: sized to the object by fill
  fill: 0.6            # radius auto: the object's bounding sphere as a share of the image half-width [0.05, 1]
  symmetry: null       # null, n (n-fold about the object's up axis) or continuous: errors also modulo it
  top_elevation: 90.0  # elevation of the 4-camera top ring, degrees [60, 90]
  light_direction: [0.6, 0.4, 1.0]  # world direction toward the simulated rig's light
  heldout_views: 24    # exact renders off the rig for the NeRF's held-out quality [1, 10000]
  heldout_share: 0.15  # folder: share of the frames kept out of training for evaluation [0, 0.5]
  seed: 0
  effects:             # a real capture's per-camera imperfections
    exposure_jitter: 0.05      # gain in 1 +- this [0, 0.5]
    white_balance_jitter: 0.03 # per-channel gain in 1 +- this [0, 0.5]
    noise_std: 0.012           # sensor noise std, share of full scale [0, 0.5]
    blur_sigma: 0.5            # Gaussian blur, px [0, 5]
  # folder / photos: auto: up (the cameras' plane; photos: the table's normal), theta 0 toward the first frame,
  # origin where the cameras look; given: the capture's own axes and units, only the origin moved (folder only)
  orient: auto
  scale: null          # null: median camera distance -> the rig radius; > 0: metres a unit of the capture's poses
  masks: auto          # auto: masks/ or alpha, else photos: geometry, folder: white; white; geometry (photos)
  sfm:                 # photos: structure from motion (pycolmap), one camera for all
    camera_model: SIMPLE_RADIAL  # SIMPLE_PINHOLE, PINHOLE, SIMPLE_RADIAL (f, cx, cy, k1), RADIAL or OPENCV
    max_image_size: 1600         # features found at this longest side, px [100, 20000]
    max_features: 8192           # SIFT features a photo [100, 100000]
    min_registered: 20           # fewer photos registered is an error [3, 100000]
    threads: 2                   # CPU threads [1, 64]
    seed: 0
  segment:             # masks from geometry; lengths are shares of the median camera distance
    table_tolerance: 0.005       # sparse points this near the table plane are the table [1e-4, 0.2]
    min_height: 0.008            # the object's points stand at least this above the table [0, 0.5]
    object_radius: 0.5           # and lie within this of the cameras' look-at axis [0.05, 2]
    hull_margin: 0.02            # their convex hull grown by this [0, 0.5]
    region_px: 6                 # its projection in a photo grown by this, px at work_size [0, 200]
    grabcut_iterations: 5        # GrabCut iterations a photo [1, 50]
    work_size: 640               # masks cut at this longest side, px, then resized [64, 8192]

backgrounds:
  source: simulate     # simulate: random pybullet rooms without the object; folder: your photos (any size)
  folder: data/backgrounds_in
  count: 240           # images [1, 100000]
  size: 160            # px, square [16, 2048]
  seed: 1
  effects: {exposure_jitter: 0.1, white_balance_jitter: 0.05, noise_std: 0.012, blur_sigma: 0.5}

testsets:
  # Sets of the true object with exact ground truth, on random streams no training input draws from.
  # scenes and shadows share their generator with Checking's backgrounds (in-house); photos and
  # rooms_heldout share no source with any training input (the assets split, drwlc/sim/assets.py).
  clean_count: 500           # the object alone on white [1, 100000]
  scenes_count: 300          # cluttered rooms [1, 100000]
  shadows_count: 200         # harsh light, patterned floors, the object anywhere (0: none)
  photos_count: 200          # the object on scikit-image's photographs, evaluation only (0: none)
  rooms_heldout_count: 200   # rooms of the evaluation assets (0: none)
  photos_scales_count: 200   # the object at any distance and place in 640x480 / 320x240 photographs (0: none)
  scales_gamma_range: [0.7, 5.0]   # photos_scales: camera distance, share of the rig radius (log-uniform)
  scales_fov_range: [50.0, 75.0]   # photos_scales: the cameras' horizontal fields of view, degrees
  simulated: auto            # auto: simulated sets for a simulated capture only; true: capture.object is the object
  size: 128                  # px, square [16, 2048]
  gamma_range: [0.85, 1.15]  # camera distance as a share of the rig radius
  min_visible: 0.4           # least visible share of an occluded object [0, 1]
  seed: 1000
  bop: true                  # also each set in BOP layout (<set>/bop) and the object's model (models/, mm)
  workers: 2                 # processes drawing the sets (the same bytes at any count) [1, 64]
  effects: {exposure_jitter: 0.08, white_balance_jitter: 0.04, noise_std: 0.012, blur_sigma: 0.5}

nerf_fit:
  # E-NeRF fitted to the rig capture, baked into a NerfTree. Lengths are in units of the reference 1.3 rig
  # radius (scaled by rig radius / 1.3); drwlc/nerf/config.py has every range.
  seed: 0
  device: cpu                # auto | cpu | cuda
  threads: 1                 # torch CPU threads (another count changes the float order, so every model after)
  min_frames: 8              # fewer rig frames is an error
  centre_tolerance: 0.1      # optical axes may miss the common centre by this share of the camera distance
  aabb: auto                 # auto (the silhouettes' visual hull) or [[xmin, ymin, zmin], [xmax, ymax, zmax]]
  aabb_margin: 0.02          # added around the hull's box
  hull: true                 # occupancy restricted to the visual hull
  hull_threshold: 0.08       # colour distance from the backdrop that counts as foreground [0, 1]
  hull_dilate_px: 2          # silhouettes grown by this, px
  hull_min_background_views: 3  # a voxel is empty once this many views see backdrop through it
  grid_levels: [16, 32, 64, 128]  # the field's dense feature grids, cells on the longest axis
  grid_features: 4           # features a grid level
  hidden: 64                 # MLP width
  coarse_res: 64             # occupancy grid (the NerfTree's coarse voxels), cells on the longest axis
  coarse_step: 1.0           # coarse sample step, coarse voxels
  pivot_threshold: 0.001     # coarse weight that makes an interval a pivot
  fine_per_pivot: 4          # fine samples a pivot interval
  pivot_dilate: 1            # neighbouring intervals refined on each side of a pivot
  max_pivots: 3              # heaviest pivots kept a ray (0: all)
  near: 0.05                 # nothing rendered nearer than this to a camera
  occupancy_momentum: 0.95   # occupancy density <- max(momentum x old, network) [0, 1]
  occupancy_threshold: 0.01  # opacity of one coarse step that marks a voxel occupied
  occupancy_interval: 16     # training steps between occupancy updates
  bounds_every: 4            # occupancy updates between refreshes of the rays' depth bounds
  steps: 1000               # 500 kept the held-out PSNR (27.44-27.72 dB) but its check models lost on the held-out sets (docs/experiments.md)
  batch_rays: 4096
  lr_grid: 0.03
  lr_mlp: 0.01
  lr_min_ratio: 0.1          # final learning rate as a share of the first (exponential decay)
  appearance: true           # per-camera colour gains (exposure, white balance)
  log_every: 25              # steps between curve points and progress updates
  checkpoint_every: 200      # steps between resumable checkpoints (.cache/nerf_fit, removed on success)
  tree_subdiv: 3             # NerfTree fine voxels a coarse voxel along each axis
  tree_visibility: 0.001     # coarse voxels no rig view weighs above this are not baked
  report_batch: 8            # views a render call in the held-out report
  figure_count: 6            # views in reports/nerf_fit/heldout.png (0: neither it nor relit.png)

watch:
  strategy: loop             # loop: theta x phi grid (the paper's loops); helix: one spiral; random: uniform draws
  theta_step: 2              # degrees between views in azimuth (divides 360); 2 and 5: the paper's Table 2, 3420 views
  phi_step: 5                # degrees between loops in elevation (divides 90)
  gamma: null                # camera distance, scene units; null: the rig radius
  fov_deg: null              # degrees; null: the rig's field of view
  size: 128                  # px, square [8, 4096]
  batch_size: 8              # views a renderer call
  random_distribution: angles  # random: uniform in (theta, phi) (angles) or over the hemisphere (sphere)
  seed: 0
  threads: 1                 # torch threads while rendering
  workers: 2                 # processes rendering, whole batches each (the same bytes at any count) [1, 64]

label_boxes:
  # The paper's morphology (Eqs. 3, 4): the occupied region by T_occ, the object by T_single, a box kept
  # when its share inside the occupied region passes T_rect.
  T_occ: 0.95                # (0, 1] with ratio mode (x the image's maximum gray), (0, 255] absolute
  T_occ_mode: ratio          # ratio | absolute
  blur_kernel: 5             # Eq. 3's Gaussian filter, px, odd (1: none)
  blur_sigma: 0.0            # its sigma, px (0: OpenCV's for the kernel size)
  T_single: 0.9              # as T_occ, for one image
  T_single_mode: ratio
  T_rect: 0.75               # (0, 1)
  close_kernel: 3            # Eq. 4's first close kernel, px, odd
  close_kernel_step: 2       # growth a retry, px, even
  close_kernel_max: 15       # largest kernel tried before the image is rejected, px
  close_kernel_shape: rect   # rect | ellipse | cross
  audit: true                # compare the boxes with the true object's (simulated capture only)
  audit_object: null         # the true object's URDF; null: capture.object
  figure_count: 15           # renders in reports/label_boxes/labelled.png
  workers: 2                 # processes rendering the audit's true object (the same boxes at any count) [1, 64]

learn:
  # DETR-DR trained on the labelled watch renders; drwlc/detr/config.py has every range.
  seed: 0
  device: auto               # auto | cpu | cuda
  nproc: 2                   # processes (torchrun): both cores, 1.27x a step (docs/experiments.md)
  threads: 1                 # torch threads a process
  model:
    input_size: 64           # network input, px (a multiple of the stride); images are letterboxed to it
    channels: [32, 64, 128]  # backbone stage widths (3 stages: stride 8)
    d_model: 128
    nhead: 8
    enc_layers: 2
    dec_layers: 2
    ffn_dim: 512
    dropout: 0.0             # [0, 1)
    num_queries: 4
    num_classes: 1
    gamma_ref: null          # the pose code's reference distance; null: the labels' median gamma
    pose_head: regress       # regress: the paper's; bins: theta / phi classified over bins + an offset, top-K
    theta_bins: 36           # bins head: circular theta bins (divides 360)
    phi_bins: 9              # bins head: phi bins over [0, 90] (divides 90)
    bin_sigma: 1.0           # bins head: soft labels' Gaussian width, bins [0.05, 10]
    bin_logit_scale: 10.0    # bins head: factor on its logits [0.01, 1000]
    bin_feature_grad: 0.3    # bins head: scale of its gradient into the shared layers [0, 1] (null: 1 / logit scale)
    hypotheses: 5            # top-K viewpoints a detection carries (regress: 1)
  steps: 1500                # optimizer steps, when epochs is null
  epochs: null               # passes over the renders instead: steps = ceil(epochs x views / batch_size)
  batch_size: 32
  lr: 0.0005
  lr_min_ratio: 0.05         # final learning rate as a share of lr (cosine)
  warmup_steps: 50
  weight_decay: 0.0001
  grad_clip: 0.1             # gradient norm (0: none)
  loss:                      # weights of the terms
    ce: 1.0
    bbox: 5.0
    giou: 2.0
    theta: 5.0
    phi: 5.0
    gamma: 2.0
    eos_coef: 0.1            # weight of the "no object" class [0, 1]
    aux: true                # the loss on every decoder layer
    pose_feature_grad: 0.1   # scale of the pose gradient into the shared layers until the gate opens [0, 1]
    pose_feature_grad_ramp: 0.2  # share of the steps over which that scale then rises to 1 [0, 1]
    pose_feature_grad_gate: 0.3  # class loss (window mean) under which the ramp starts (0: at step 0)
  matcher: {cost_class: 1.0, cost_bbox: 5.0, cost_giou: 2.0}  # costs of matching queries to objects
  augment:
    enabled: true
    scale: [0.75, 1.33]      # zoom range, log-uniform
    shift: 0.25              # shift, share of the image
    background: true         # random background colour
    white_prob: 0.3          # chance of keeping the white backdrop [0, 1]
    min_visible: 0.5         # least share of the object left in the frame [0, 1]
    render_background: [1.0, 1.0, 1.0]  # the renders' backdrop colour
    effects: {exposure_jitter: 0.08, white_balance_jitter: 0.04, noise_std: 0.008, blur_sigma: 0.3}
  checkpoint_every: 250      # steps between resumable checkpoints (.cache/learn, removed on success)
  log_every: 10
  num_workers: 0
  prefetch: false            # the next batch drawn on a second thread (the same batches); off: nproc 2 holds both cores

check:
  # DETR-DR fine-tuned with the frozen NerfTree (clean renders train pose) and the backgrounds (composites).
  seed: 0
  device: auto
  threads: 1
  prefetch: true             # the next step's renders and composites drawn on a second thread (the same batches)
  steps: 800
  R: 2000                    # random NerfTree viewpoints rendered over the run (the paper: 5000)
  pool_size: 64              # renders held at once
  render_batch: 16           # views a render call
  render_size: null          # px; null: the watch renders' size
  fov_deg: null              # degrees; null: the watch renders' field of view
  gamma_range: [0.85, 1.15]  # render distances, share of the rig radius
  pose_batch: 16             # clean renders a step (pose, and detection with render_detection)
  composite_batch: 16        # composites a step (detection, and pose with composite_pose)
  pose_augment: true         # learn's augmentation on the clean renders
  lr: 0.0003
  shared_lr_scale: 0.5       # lr multiplier of the shared features (backbone, transformer)
  pose_lr_scale: 1.0         # lr multiplier of the pose head
  lr_min_ratio: 0.1
  warmup_steps: 20
  weight_decay: 0.0001
  grad_clip: 0.1
  pose_loss: iou             # iou (the paper's Eq. 5), code (learn's pose loss) or iou+code (for the bins head)
  loss:                      # weights of the terms
    iou: 2.0
    code: 2.0
    gamma: 2.0
    ce: 1.0
    giou: 2.0
    bbox: 0.0
    eos_coef: 0.1
    phi_offset: 0.0          # degrees added to both elevations in Eq. 5 (0: the paper's)
  render_detection: true     # clean renders train detection too (false: the paper, composites only)
  composite_pose: true       # composites train pose too (false: the paper, renders only)
  checkpoint_every: 100
  log_every: 10
  composite:
    mask: morphology         # the cut-out: morphology AND Rect (the paper) or alpha
    T_single: 0.9
    close_kernel: 3          # px, odd
    objects: [1, 3]          # pasted objects a composite [min, max]
    empty: 0.2               # chance a composite has no object: a negative [0, 1]
    aspect: 0.3              # chance a composite is cut to an aspect in [1/2, 2] and letterboxed on white [0, 1]
    scale: [0.4, 1.8]        # pasted size, share of the render (log-uniform)
    min_visible: 0.3         # least visible share of a pasted object to keep its label [0, 1]
    min_pixels: 12           # least visible pixels of a pasted object to keep its label
    background_scale_min: 0.4  # background crop side, share of the photo's short side (0, 1]
    camera_effects: true     # learn.augment.effects on each composite
    border: 0.33             # share of a pasted object that may lie outside the image, a side [0, 0.9]
    # What a real room does to the object: chances and strengths, 0: off.
    light: 0.0               # directional ramp across the object: gain 1 +- this at its edges [0, 2]
    colour_cast: 0.0         # per-channel gain in 1 +- this [0, 1]
    gamma: 0.0               # the object's gamma in [1 / (1 + g), 1 + g] [0, 3]
    exposure: 0.0            # gain in 1 +- this [0, 1]
    shadow: 0.0              # chance of a cast shadow under and beside each object [0, 1]
    occluder: 0.0            # chance of an occluder over each object [0, 1]
    distractors: 0.0         # chance of look-alike negatives [0, 1]
    # Domain randomisation (drwlc/sim/textures.py): chances and strengths, 0: off.
    procedural: 0.0          # chance a background is a procedural texture [0, 1]
    textures: [noise, stripes, checkers, gradient, polygons, colour]  # the procedural kinds drawn
    background_turn: 0.0     # chance a background is turned (upside down, 90 degrees) [0, 1]
    background_jitter: 0.0   # strength of every background's colour jitter [0, 1]
    feather: 0.0             # chance the object's edge is feathered [0, 1]
    defocus: 0.0             # chance the object is out of focus [0, 1]
    motion_blur: 0.0         # chance the object is motion-blurred [0, 1]
    blur_px: 2.0             # largest feather / defocus sigma and motion half-length, px [0.1, 50]
    noise: 0.0               # camera noise std over the composite, share of full scale [0, 0.5]
    occluder_texture: 0.0    # chance an occluder is a procedural patch [0, 1]
    shapes: 0.0              # chance of 1-4 procedural shapes as negatives [0, 1]
    min_background_px: 16    # a background photo's short side at least this, px [1, 4096]

crop_pose:
  # The crop pose model (drwlc.croppose): CoordNet from a detection's crop to the visible mask and dense
  # object coordinates, trained on NerfTree renders; PnP-RANSAC on its output gives R, t with roll.
  seed: 0
  threads: 1                 # torch threads while training (one: it runs beside check under `drwlc repro`)
  size: 64                   # the crop's side, px (the output grid is half); a multiple of 2^len(channels)
  margin: 0.15               # the crop: the box's larger side grown by this share on each side
  channels: [16, 32, 64, 128]  # CoordNet's widths, a resolution halving each
  views: 4000                # NerfTree crops rendered for training
  render_batch: 200          # crops a renderer call
  gamma_range: [0.7, 3.0]    # camera distance, share of the rig radius (log-uniform)
  roll_deg: 45.0             # camera roll in +- this, degrees
  fov_range: [40.0, 75.0]    # the image's horizontal field of view, degrees
  box_shift: 0.05            # box centre error, share of its side (normal sigma)
  box_scale: 0.08            # box side error (log-normal sigma)
  procedural: 0.2            # chance a crop's background is a procedural texture (else a backgrounds photo)
  occluder: 0.4              # chance of an occluder over the object
  light: 0.3                 # the object's colour jitter strength [0, 1]
  shade: 0.5                 # a light from one side: gain 1 +- shade across the object [0, 2]
  shadow: 0.4                # chance of a soft shadow over part of the crop, object included [0, 1]
  noise: 0.03                # camera noise std in [0, noise] of full scale
  steps: 1500
  batch_size: 32
  lr: 0.002
  lr_min_ratio: 0.05
  warmup_steps: 50
  weight_decay: 0.0001
  w_mask: 1.0                # loss weight of the visible mask (BCE)
  w_coords: 3.0              # loss weight of the object coordinates (L1, least over the symmetry's turns)
  heldout: 200               # synthetic held-out crops the stage's metrics are measured on
  log_every: 25
  min_confidence: 0.5        # PnP on the cells whose visible probability exceeds this
  ransac_px: 1.5             # RANSAC inlier threshold, output cells
  ransac_iterations: 150
  min_points: 12             # fewer confident cells: no crop pose

evaluate:
  paper_count: 300           # NerfTree views of the paper protocol (the paper: 1800 and 5400)
  paper_seed: 5000
  sets: [paper, clean, scenes, shadows, photos, rooms_heldout, photos_rolled, rooms_heldout_rolled, photos_scales,
         capture_heldout, capture_composite]
  roll_deg: 45.0             # photos_rolled, rooms_heldout_rolled: those sets with the camera rolled in +- this, deg
  score_threshold: 0.05      # detections scored below this are dropped [0, 1]
  top_k: 1                   # detections kept an image: one object to find
  figure_count: 12
  bootstrap: 1000            # resamples of a set's images: each headline number's 95% interval (0: none)
  threads: 1
  workers: 2                 # processes detecting, each model on each set (the same results at any count) [1, 64]
  extra_sets: all            # your own test images: all, or folder names under data/extra_sets (COCO or BOP)
  refine_model: check        # the model refined by render-and-compare into `refined` (null: none)
  detection:                 # an image of any size: the whole of it, then tiles, merged (drwlc/detr/multiscale.py)
    tiles: true              # the tiled levels (false: the whole image only)
    min_object_px: 24.0      # the smallest object to find: its box's longer side, px
    input_object_px: 12.0    # ... and the least it must span at the network input, px
    overlap: 0.5             # tiles of one level overlap by this share of their side [0, 0.9]
    max_tiles: 256           # at most this many tiles an image (coarse levels first)
    edge_px: 1.0             # a box this near a tile's inner side was cut by it: dropped, px
    nms_iou: 0.5             # detections overlapping a better one this much are dropped
    redetect: true           # each kept detection detected again in a crop that frames it
    redetect_fill: 0.45      # the object's share of that crop's side
    redetect_iou: 0.3        # the crop's detection must overlap the first box this much
    redetect_zoom: 2.0       # ... and only where that crop magnifies the object at least this much
    batch_size: 64           # windows a forward pass

refine:
  # Render-and-compare refinement of a detection's 6-DoF pose through the NerfTree, coarse to fine:
  # a level a list entry.
  rays: [300, 1600, 4000]    # at most this many of the crop's pixels a level
  blur: [1.5, 1.0, 0.5]      # image and render compared blurred by this many of those pixels
  iterations: [6, 5, 2]      # Levenberg-Marquardt steps a level
  alternative_iterations: 4  # first-level steps of the starts other than the detection's
  finalist_margin: 0.02      # another start goes on to the finer levels within this of the detection's score
  finalists: 1               # other starts that go on to the finer levels [0, 16]
  switch_margin: 0.02        # another start replaces the detection's only if it scores this much higher [0, 1]
  margin: 0.25               # the crop: the box grown by this share of its size a side [0, 2]
  damping: 0.01              # Levenberg-Marquardt's initial damping
  align_box: true            # each start first moved and scaled so its silhouette fills the box
  pole_start_above: 60.0     # also start from the top view when phi is above this, degrees
  hypothesis_starts: 2       # the detection's next top-K hypotheses (bins head) tried as starts [0, 99]
  template_starts: 3         # viewpoints of the template match (the crop against NerfTree renders) tried [0, 32]
  template_step: [10.0, 10.0]  # the template grid's theta and phi steps, degrees
  template_size: 32          # templates' side, px [8, 128]
  template_separation: 20.0  # degrees of viewing direction between template starts
  template_box_scales: [0.87, 1.0, 1.15]  # the match also about the box scaled by each [0.5, 2]
  template_box_shift: 0.1    # ... and shifted by this share of its larger side each way [0, 0.5]
  template_box_start: true   # a template start placed on the box it matched best
  crop_start: first          # the crop pose model's PnP pose as a start: first (the detection's role), extra or none
  w_colour: 1.0              # weight of the colour term (per-channel gain and offset fitted each step)
  w_gradient: 1.0            # weight of the image-gradient term (edges, texture)
  roll_prior: 0.1            # weight of the prior that the view is not rolled, per rad^2
  roll_prior_last_power: 8.0 # last level: the prior x (sin^2 phi) to this power, held near the top view (0: off)
  huber: 1.0                 # Huber scale: residuals beyond this count linearly [1e-6, 10]
  score: robust              # the score that picks starts and keeps a refinement: robust or ncc (raw colour)
  score_edge_share: 0.5      # robust score: the edge agreement's share (the rest: region agreement) [0, 1]
  min_gain: 0.0              # keep the refined pose only if its score beats the start's by this [-1, 1]
  refit_box: true            # a kept refined pose's box is its NerfTree silhouette's (the detector's: detector_bbox)
  subset: 100                # refine only the first this many images a set (0: all); the intervals say its cost
  workers: 2                 # processes refining a set's images (the same results at any count) [1, 64]
