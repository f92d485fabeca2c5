"""The `refine` section of params.yaml: render-and-compare refinement of a detection's 6-DoF pose."""

from __future__ import annotations

from dataclasses import dataclass

from drwlc.core.config import knob


@dataclass(frozen=True)
class RefineConfig:
    """Render-and-compare refinement of a detection's 6-DoF pose through the NerfTree, coarse to
    fine (a level a list entry), from the detection's, the crop pose model's and the template
    match's starts (the refine stage)."""

    # Coarse to fine, a level a list entry: at most `rays[i]` of the crop's own pixels (every
    # k-th row and column), compared blurred by `blur[i]` of those pixels, for `iterations[i]`
    # Levenberg-Marquardt steps.
    rays: list = knob([300, 1600, 4000], items=(16, 100000), help="at most this many of the crop's pixels a level")
    blur: list = knob([1.5, 1.0, 0.5], items=(0.0, 20.0),
                      help="image and render compared blurred by this many of those pixels")
    iterations: list = knob([6, 5, 2], items=(0, 200), help="Levenberg-Marquardt steps a level")
    alternative_iterations: int = knob(4, 0, 200, fixed=True,
                                                  help="first-level steps of the starts other than the detection's")
    finalist_margin: float = knob(0.02, 0.0, 1.0,
 fixed=True,
                                  help="another start goes on to the finer levels within this of the detection's score")
    finalists: int = knob(1, 0, 16, fixed=True, help="other starts that go on to the finer levels")
    switch_margin: float = knob(0.02, 0.0, 1.0,
 fixed=True,
                                help="another start replaces the detection's only if it scores this much higher")
    margin: float = knob(0.25, 0.0, 2.0, fixed=True, help="the crop: the box grown by this share of its size a side")
    damping: float = knob(1e-2, 0.0, 1e6, fixed=True, help="Levenberg-Marquardt's initial damping")
    # Starts where the regression may be wrong: the detector's pose, the top view when phi is high;
    # each runs the first level, the best ones go on.
    align_box: bool = knob(True, fixed=True, help="each start first moved and scaled so its silhouette fills the box")
    pole_start_above: float = knob(60.0, 0.0, 90.0, fixed=True,
                                                    help="also start from the top view when phi is above this, degrees")
    # Template hypotheses (drwlc.refine.templates): the crop matched against NerfTree renders of a
    # viewpoint grid (theta every template_step[0] degrees, phi every template_step[1]) at
    # template_size px; the best template_starts viewpoints, template_separation degrees of
    # viewing direction apart and from the detection's, tried as starts (0: none rendered).
    template_starts: int = knob(3, 0, 32,
                                help="viewpoints of the template match (the crop against NerfTree renders) tried")
    template_step: list = knob([10.0, 10.0], items=(1.0, 90.0), fixed=True,
                                                                help="the template grid's theta and phi steps, degrees")
    template_size: int = knob(32, 8, 128, fixed=True, help="templates' side, px")
    template_separation: float = knob(20.0, 0.0, 180.0, fixed=True,
                                                        help="degrees of viewing direction between template starts")
    # The match also about the box scaled by each of these and shifted by this share of its
    # larger side (a loose detector box in clutter; `drwlc.refine.templates.jittered_boxes`).
    template_box_scales: list = knob([0.87, 1.0, 1.15], items=(0.5, 2.0),
                                     fixed=True, help="the match also about the box scaled by each")
    template_box_shift: float = knob(0.1, 0.0, 0.5, fixed=True,
                                                    help="... and shifted by this share of its larger side each way")
    template_box_start: bool = knob(True, fixed=True, help="a template start placed on the box it matched best")
    # The crop pose model's PnP pose (the crop_pose stage; drwlc.croppose) as a start: first (in the
    # detection's role: its full first level, the others' switch margin to beat), extra (one more
    # start) or none.
    crop_start: str = knob("first", choices=("first", "extra", "none"),
                           help="the crop pose model's PnP pose as a start: first (the detection's role), extra "
                                "or none")
    # Loss weights: colour (per-channel affine gain and offset fitted each step) and image
    # gradients (unchanged by the offset: edges and texture).
    w_colour: float = knob(1.0, 0.0, 1e6,
                           fixed=True, help="weight of the colour term (per-channel gain and offset fitted each step)")
    w_gradient: float = knob(1.0, 0.0, 1e6, fixed=True, help="weight of the image-gradient term (edges, texture)")
    # none with a crop pose start (PnP measured the roll)
    roll_prior: float = knob(0.1, 0.0, 1e6, fixed=True,
                                            help="weight of the prior that the view is not rolled, per rad^2")
    # On the last level, the prior's weight also times the pose's pole closeness to this power
    # (0: as on the levels before): held near the top view only, where roll and theta look
    # alike; elsewhere a rolled camera's image says its roll (`Refiner.finer_levels`).
    roll_prior_last_power: float = knob(8.0, 0.0, 100.0,
 fixed=True,
                                        help="last level: the prior x (sin^2 phi) to this power, held near the "
                                             "top view (0: off)")
    huber: float = knob(1.0, 1e-6, 10.0, fixed=True, help="Huber scale: residuals beyond this count linearly")
    # The score that picks starts and keeps or drops a refinement: ncc (raw colour) or robust
    # (region agreement with the crop's own colour statistics and edge-orientation agreement, in
    # shares 1 - score_edge_share and score_edge_share; drwlc.refine.robust).
    score: str = knob("robust", choices=("ncc", "robust"),
                      help="the score that picks starts and keeps a refinement: robust or ncc (raw colour)")
    score_edge_share: float = knob(0.5, 0.0, 1.0,
 fixed=True,
                                   help="robust score: the edge agreement's share (the rest: region agreement)")
    min_gain: float = knob(0.0, -1.0, 1.0, fixed=True,
                                           help="keep the refined pose only if its score beats the start's by this")
    refit_box: bool = knob(True, help="a kept refined pose's box is its NerfTree silhouette's (the detector's: "
                                      "detector_bbox)")
    subset: int = knob(100, 0, 10**7,
                       help="refine only the first this many images a set (0: all); the intervals say its cost")

    def validate(self, where) -> None:
        if not self.rays or not len(self.rays) == len(self.blur) == len(self.iterations):
            raise where.error(f": rays={self.rays!r}, blur={self.blur!r} and iterations={self.iterations!r} must be "
                              "lists of one length (a level each)")
        if len(self.template_step) != 2:
            raise where.error(f".template_step={self.template_step!r} must be [theta step, phi step] in degrees")
