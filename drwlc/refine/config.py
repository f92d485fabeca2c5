"""The `refine` section of params.yaml: render-and-compare refinement of a detection's 6-DoF pose.

The defaults are params.yaml's (tests/test_config.py holds them to it).
"""

from __future__ import annotations

from dataclasses import dataclass

from drwlc.core.config import knob


@dataclass(frozen=True)
class RefineConfig:
    # Coarse to fine, a level a list entry: at most `rays[i]` of the crop's own pixels (every
    # k-th row and column), compared blurred by `blur[i]` of those pixels, for `iterations[i]`
    # Levenberg-Marquardt steps.
    rays: list = knob([300, 1600, 4000], items=(16, 100000))
    blur: list = knob([1.5, 1.0, 0.5], items=(0.0, 20.0))
    iterations: list = knob([6, 5, 2], items=(0, 200))
    alternative_iterations: int = knob(4, 0, 200)  # first-level steps of the starts other than the detection's
    finalist_margin: float = knob(0.02, 0.0, 1.0)  # the best other starts go on if their score is within this of the
                                                   # detection's or above
    finalists: int = knob(1, 0, 16)                # other starts (best first-level score) that go on to the finer
                                                   # levels
    switch_margin: float = knob(0.02, 0.0, 1.0)    # at the end another start wins only if its score beats the
                                                   # detection's by this
    margin: float = knob(0.25, 0.0, 2.0)      # the crop: the box grown by this share of its size on each side
    damping: float = knob(1e-2, 0.0, 1e6)    # Levenberg-Marquardt's initial damping (its step size)
    # Starts where the regression may be wrong: the detector's pose, its next hypotheses, the top
    # view when phi is high; each runs the first level, the best ones go on.
    align_box: bool = knob(True)   # first move and scale each start so its silhouette fills the box
    pole_start_above: float = knob(60.0, 0.0, 90.0)  # a top-view start when phi exceeds this (90: never)
    hypothesis_starts: int = knob(2, 0, 99)         # the detection's next top-K hypotheses (bins head) tried as starts
    # Template hypotheses (drwlc.refine.templates): the crop matched against NerfTree renders of a
    # viewpoint grid (theta every template_step[0] degrees, phi every template_step[1]) at
    # template_size px; the best template_starts viewpoints, template_separation degrees of
    # viewing direction apart and from the detection's, tried as starts (0: none rendered).
    template_starts: int = knob(3, 0, 32)
    template_step: list = knob([10.0, 10.0], items=(1.0, 90.0))
    template_size: int = knob(32, 8, 128)
    template_separation: float = knob(20.0, 0.0, 180.0)
    # The match also about the box scaled by each of these and shifted by this share of its
    # larger side (a loose detector box in clutter; `drwlc.refine.templates.jittered_boxes`).
    template_box_scales: list = knob([0.87, 1.0, 1.15], items=(0.5, 2.0))
    template_box_shift: float = knob(0.1, 0.0, 0.5)
    template_box_start: bool = knob(True)  # a template start placed on the box it matched best (else the detection's)
    # The crop pose model's PnP pose (the crop_pose stage; drwlc.croppose) as a start: first (in the
    # detection's role: its full first level, the others' switch margin to beat), extra (one more
    # start) or none.
    crop_start: str = knob("first", choices=("first", "extra", "none"))
    # Loss weights: colour (per-channel affine gain and offset fitted each step) and image
    # gradients (unchanged by the offset: edges and texture).
    w_colour: float = knob(1.0, 0.0, 1e6)
    w_gradient: float = knob(1.0, 0.0, 1e6)
    # weight of the prior that the view is not rolled (per rad^2); none with a crop pose start (PnP measured the roll)
    roll_prior: float = knob(0.1, 0.0, 1e6)
    # On the last level, the prior's weight also times the pose's pole closeness to this power
    # (0: as on the levels before): held near the top view only, where roll and theta look
    # alike; elsewhere a rolled camera's image says its roll (`Refiner.finer_levels`).
    roll_prior_last_power: float = knob(8.0, 0.0, 100.0)
    huber: float = knob(1.0, 1e-6, 10.0)      # residuals beyond this (colour units) count linearly
    # The score that picks starts and keeps or drops a refinement: ncc (raw colour) or robust
    # (region agreement with the crop's own colour statistics and edge-orientation agreement, in
    # shares 1 - score_edge_share and score_edge_share; drwlc.refine.robust).
    score: str = knob("robust", choices=("ncc", "robust"))
    score_edge_share: float = knob(0.5, 0.0, 1.0)
    min_gain: float = knob(0.0, -1.0, 1.0)    # keep the refined pose only if its score beats the start by this
    refit_box: bool = knob(True)              # a kept refined pose's box is its silhouette's (the detector's:
                                              # detector_bbox)
    subset: int = knob(100, 0, 10**7)         # the refine stage: only the first this many images a set (0: all)
    # the refine stage: processes refining a set's images side by side (the stage is otherwise one core;
    # the results are the same at any count, `drwlc.refine.parallel`).
    workers: int = knob(2, 1, 64)

    def validate(self, where) -> None:
        if not self.rays or not len(self.rays) == len(self.blur) == len(self.iterations):
            raise where.error(f": rays={self.rays!r}, blur={self.blur!r} and iterations={self.iterations!r} must be "
                              "lists of one length (a level each)")
        if len(self.template_step) != 2:
            raise where.error(f".template_step={self.template_step!r} must be [theta step, phi step] in degrees")
