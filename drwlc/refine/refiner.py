"""Render-and-compare refinement of a detection's 6-DoF pose through the NerfTree.

From an image, a detection (box and the regression's theta, phi, gamma) and the camera's
intrinsics:

1. starts: the crop pose model's (PnP on the crop's dense correspondences, roll included:
   `drwlc.croppose`, when the refiner has one; first by default, `refine.crop_start`), the
   detection's pose (`drwlc.geometry.pose6d.pose_to_Rt`, at the box centre, roll 0), the top
   view when phi is high (the head may have confused them) and the viewpoints whose NerfTree
   renders best match the crop
   (`drwlc.refine.templates`: found without the detector, so a head that never learnt the
   object's viewpoint still gives refinement a start near the truth);
2. each start runs the first (coarse) level: Levenberg-Marquardt steps on the pose
   (`drwlc.refine.crop.step`) against the loss of `drwlc.refine.loss`, with the Jacobians of
   the NerfTree's render of the crop's rays (`Renderer.render_jacobian`, compiled);
3. the detection's start and the best-scoring `finalists` others go on through the finer
   levels, and at the end another one wins only if its score beats the detection's by
   `switch_margin`;
4. the refined pose is kept only if its score beats the start's (by `min_gain`) at the finest
   level; otherwise the unrefined pose stays, flagged;
5. with `refit_box`, a kept pose's box is its own silhouette's (`Refiner.silhouette_box`): in
   clutter the detector's box is often loose or shifted (a red sleeve beside the red car), the
   NerfTree's outline at the refined pose much less so.

The score is `score`'s kind (`drwlc.refine.loss.evaluate`): by default the robust one of
`drwlc.refine.robust` (region and edge agreement), which shadows and clutter move less than
raw colour's normalised cross-correlation.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np
import torch

from drwlc.geometry.boxes import mask_to_box
from drwlc.geometry.detection_pose import detection_Rt
from drwlc.geometry.intrinsics import Intrinsics
from drwlc.geometry.pose6d import Rt_to_pose, pole_closeness, pose_to_Rt, roll_of, rotation_error_deg
from drwlc.geometry.viewpoint import camera_position
from drwlc.refine.config import RefineConfig
from drwlc.refine.crop import Crop, anchor_at_box, crop_bounds, crop_level, object_rays, step
from drwlc.refine.loss import Evaluation, blur, evaluate
from drwlc.refine.render import BLACK

SAME_POSE_DEG = 3.0      # coarse-level poses this close in rotation are one finalist


@dataclass
class Refined:
    """A refinement's outcome: the pose kept (R, t and its viewpoint), whether it is the
    refined one, the scores at the start and at the end, the start that won, and the time."""

    r: np.ndarray
    t: np.ndarray
    pose: dict
    refined: bool
    score: float
    start_score: float
    start: str
    seconds: float
    scores: dict | None = None  # every score kind's at the start and the end: {"start": {...}, "end": {...}}
    templates: list | None = None  # the template match's viewpoints [{theta, phi, match}], best first
    box: list | None = None  # [x, y, w, h] of the refined pose's silhouette (`refit_box`), else None
    crop: object | None = None  # the crop pose model's pose (`drwlc.croppose.pnp.CropPose`), before refinement

    def as_result(self) -> dict:
        """The fields a COCO result gains (R row-major, t in scene units; the box with `refit_box`,
        the detector's kept as ``detector_bbox``)."""
        return {**({"bbox": self.box} if self.box is not None else {}), "theta": float(self.pose["theta"]),
                "phi": float(self.pose["phi"]), "gamma": float(self.pose["gamma"]),
                "roll": float(self.pose["roll"]), "R": self.r.reshape(-1).tolist(), "t": self.t.tolist(),
                "refined": bool(self.refined), "refine_score": float(self.score),
                "refine_start_score": float(self.start_score), "refine_start": self.start,
                "refine_seconds": float(self.seconds), **({"refine_scores": self.scores} if self.scores else {}),
                **({"template_hypotheses": self.templates} if self.templates else {}),
                **({"crop_R": self.crop.r.reshape(-1).tolist(), "crop_t": self.crop.t.tolist(),
                    "crop_inliers": self.crop.inliers} if self.crop is not None else {})}


def detection_pose(det: dict, intr: Intrinsics, box=None) -> tuple[np.ndarray, np.ndarray]:
    """(R, t) of a detection's (theta, phi, gamma) seen at the centre of its box (or `box`),
    no roll (`drwlc.geometry.detection_pose.detection_Rt`)."""
    return detection_Rt(det if box is None else {**det, "bbox": box}, intr)


def start_viewpoints(det: dict, cfg: RefineConfig) -> list[tuple[str, dict]]:
    """(name, viewpoint as a detection {theta, phi, gamma, ...}) of every start but the template
    match's, the detection's first, each on the detection's box."""
    out = [("detection", det)]
    if det["phi"] > cfg.pole_start_above:
        out.append(("top view", {**det, "phi": 89.0}))
    return out


def template_starts(det: dict, matched: list[dict], cfg: RefineConfig) -> list[dict]:
    """The first `template_starts` of the template match's viewpoints that are more than
    `template_separation` from the viewpoint of every other start (`start_viewpoints`): a
    template near one of them adds nothing but time."""
    dirs = np.stack([camera_position(float(v["theta"]), float(v["phi"]), 1.0) for _, v in start_viewpoints(det, cfg)])
    cos_sep = np.cos(np.radians(cfg.template_separation))
    far = [v for v in matched if (dirs @ camera_position(v["theta"], v["phi"], 1.0)).max() <= cos_sep]
    return far[:cfg.template_starts]


def starts(det: dict, intr: Intrinsics, cfg: RefineConfig,
           templates: list[dict] = ()) -> list[tuple[str, np.ndarray, np.ndarray, list]]:
    """(name, R, t, box) of the starting poses, the detection's first, each with the box it is
    aligned to (`Refiner.align_to_box`); `templates` are viewpoints ({theta, phi, box}) of
    the template match (`template_starts`), on the box they matched best with
    `template_box_start`, else on the detection's."""
    out = [(name, *detection_pose(view, intr), det["bbox"]) for name, view in start_viewpoints(det, cfg)]
    for k, view in enumerate(templates):
        box = view.get("box") if cfg.template_box_start and view.get("box") is not None else det["bbox"]
        out.append((f"template {k + 1}", *detection_pose({**det, "theta": view["theta"], "phi": view["phi"]}, intr,
                                                          box=box), box))
    return out


class Refiner:
    """Refines detections with one renderer (a `drwlc.nerf.render.Renderer` of the NerfTree)."""

    def __init__(self, renderer, cfg: RefineConfig, crop_pose=None):
        """`crop_pose`: a crop pose model (`drwlc.croppose.pnp.CropPoseEstimator`), whose PnP pose
        is a start (`refine.crop_start`), or None."""
        self.renderer, self.cfg, self.crop_pose = renderer, cfg, crop_pose
        self.prior_weight = cfg.roll_prior  # the roll prior's weight (`roll_prior`)
        self.templates = None
        if cfg.template_starts:
            from drwlc.refine.templates import TemplateBank

            self.templates = TemplateBank.render(renderer, *cfg.template_step, cfg.template_size)
        self.box = renderer.occupancy.aabb.numpy()
        self.lead = 2.0 * renderer.sampling.near  # ray origins this far before the box: past `near`

    def render(self, r, t, crop: Crop, intr: Intrinsics, jacobian: bool):
        o, d, d_o, d_d = object_rays(r, t, crop, intr)
        o, d_o = anchor_at_box(o, d, d_o, d_d, self.box, self.lead)
        if jacobian:
            rgb, alpha, j_rgb, j_alpha = self.renderer.render_jacobian(o, d, d_o, d_d, BLACK)
            return (rgb.numpy().astype(np.float64), alpha.numpy().astype(np.float64),
                    j_rgb.numpy().astype(np.float64), j_alpha.numpy().astype(np.float64))
        out = self.renderer.render_rays(torch.from_numpy(o).float(), torch.from_numpy(d).float(), BLACK)
        return out["rgb"].numpy().astype(np.float64), out["alpha"].numpy().astype(np.float64), None, None

    def evaluate(self, r, t, crop: Crop, intr: Intrinsics, sigma: float, jacobian: bool = True,
                 model=None) -> Evaluation:
        rgb, alpha, j_rgb, j_alpha = self.render(r, t, crop, intr, jacobian)
        image = crop.image.reshape(-1, 3)
        return evaluate(image, blur(image, crop.shape, sigma), rgb, alpha, j_rgb, j_alpha, crop.shape,
                        crop.ring.reshape(-1), sigma, self.cfg, model)

    def roll_prior(self, r, t, intr: Intrinsics, upright: float = 1.0):
        """(cost, gradient (6,), Gauss-Newton matrix (6, 6)) of the prior that the image is not
        rolled about the ray to the object: the detector learnt upright views, and near the top
        view a roll and a turn of theta look alike, so the images alone leave them loose. Its
        weight times `upright` (on the last level, `Refiner.finer_levels`); with a crop pose there
        is none (set by `refine`): PnP measured the roll, and a hand-held camera is rolled as often
        as not."""
        w = self.prior_weight * float(upright)
        if not w:
            return 0.0, np.zeros(6), np.zeros((6, 6))
        roll, d_roll = roll_of(r, t)
        jac = np.concatenate([d_roll, np.zeros(3)])  # the ray's own turn with t is left out: it is small
        return 0.5 * w * roll * roll, w * roll * jac, w * np.outer(jac, jac)

    def level(self, r, t, crop: Crop, intr: Intrinsics, sigma: float, iterations: int, upright: float = 1.0):
        """Levenberg-Marquardt on one level (the roll prior's weight times `upright`): (R, t, its evaluation)."""
        cur = self.with_prior(self.evaluate(r, t, crop, intr, sigma), r, t, intr, upright)
        lam = self.cfg.damping
        for _ in range(iterations):
            a = cur.hessian + lam * np.diag(np.diag(cur.hessian)) + 1e-9 * np.eye(6)
            xi = -np.linalg.solve(a, cur.gradient)
            r2, t2 = step(r, t, xi)
            if t2[2] <= 1e-3:  # the object would pass behind the camera
                lam *= 4.0
                continue
            cand = self.with_prior(self.evaluate(r2, t2, crop, intr, sigma), r2, t2, intr, upright)
            # Judged with the colour model of the pose the step started from: like with like.
            image = crop.image.reshape(-1, 3)
            judged = evaluate(image, blur(image, crop.shape, sigma), cand.rgb, cand.alpha, None, None, crop.shape,
                              crop.ring.reshape(-1), sigma, self.cfg, cur.model).cost + \
                self.roll_prior(r2, t2, intr, upright)[0]
            if judged < cur.cost:
                r, t, cur, lam = r2, t2, cand, max(lam / 3.0, 1e-7)
            else:
                lam *= 4.0
        return r, t, cur

    def finer_levels(self, r, t, ev: Evaluation, crops: list, intr: Intrinsics):
        """The levels after the first (`crops` theirs, coarse to fine) from (R, t) and the first
        level's evaluation `ev`: (R, t, the last level's evaluation). On the last level the roll
        prior's weight is times the pose's pole closeness to `roll_prior_last_power`: by then the
        pose is near its end and the image can say its roll (the test images' cameras are rolled
        a few degrees, and the prior pulls them upright), except near the top view, where a roll
        and a turn of theta look alike."""
        cfg = self.cfg
        levels = list(zip(crops, cfg.blur[1:], cfg.iterations[1:]))
        for k, (crop, sigma, iterations) in enumerate(levels):
            weight = 1.0
            if k == len(levels) - 1 and cfg.roll_prior_last_power:
                weight *= pole_closeness(r, t) ** cfg.roll_prior_last_power
            r, t, ev = self.level(r, t, crop, intr, sigma, iterations, weight)
        return r, t, ev

    def with_prior(self, ev: Evaluation, r, t, intr: Intrinsics, upright: float = 1.0) -> Evaluation:
        cost, grad, h = self.roll_prior(r, t, intr, upright)
        ev.cost, ev.gradient, ev.hessian = ev.cost + cost, ev.gradient + grad, ev.hessian + h
        return ev

    def align_to_box(self, r, t, box, crop: Crop, intr: Intrinsics):
        """The pose moved and scaled so that its silhouette's box sits on the detection box:
        the box's centre, and its larger side (occlusion shrinks the other first) set the
        shift across the image and the distance; the viewpoint is kept."""
        _, alpha, _, _ = self.render(r, t, crop, intr, jacobian=False)
        inside = alpha.reshape(crop.shape) > 0.5
        if inside.sum() < 4:
            return r, t
        u, v = crop.u[inside], crop.v[inside]
        x, y, w, h = box
        scale = max((u.max() - u.min()) / max(w, 1e-6), (v.max() - v.min()) / max(h, 1e-6))
        pose = Rt_to_pose(r, t, intr)
        du, dv = x + w / 2 - (u.max() + u.min()) / 2, y + h / 2 - (v.max() + v.min()) / 2
        return pose_to_Rt(pose["theta"], pose["phi"], pose["gamma"] * float(np.clip(scale, 0.7, 1.4)), pose["roll"],
                          pose["u"] + du, pose["v"] + dv, intr)

    def template_match(self, image: np.ndarray, det: dict, scored=None) -> list[dict]:
        """The template match's best viewpoints [{theta, phi, match, box}] for a detection, best
        first, at least five (evaluate's top-K recall), or none without templates; `scored`: the
        crop's `TemplateBank.match`, when already computed."""
        if self.templates is None:
            return []
        cfg = self.cfg
        return self.templates.hypotheses(image, det["bbox"], max(cfg.template_starts + 1, 5), cfg.template_separation,
                                         scored, cfg.template_box_scales, cfg.template_box_shift)

    def refine(self, image: np.ndarray, det: dict, intr: Intrinsics) -> Refined | None:
        """Refine one detection in a float image (H, W, 3) in [0, 1]; None when its box leaves no crop."""
        started = time.perf_counter()
        cfg = self.cfg
        bounds = crop_bounds(det["bbox"], cfg.margin, intr.width, intr.height)
        if bounds is None:
            return None
        crops = [crop_level(image, bounds, n, det["bbox"]) for n in cfg.rays]
        scored = self.templates.match(image, det["bbox"], cfg.template_box_scales,
                                      cfg.template_box_shift) if self.templates else None
        matched = self.template_match(image, det, scored)
        views = template_starts(det, matched, cfg)
        first = starts(det, intr, cfg, views)
        if cfg.align_box:
            first = [(name, *self.align_to_box(r, t, box, crops[0], intr)) for name, r, t, box in first]
        else:
            first = [(name, r, t) for name, r, t, _ in first]
        crop = self.crop_start(image, det, intr)
        # This refinement's roll prior (the refiner serves one detection at a time).
        self.prior_weight = cfg.roll_prior if crop is None else 0.0
        if crop is not None:
            # PnP's translation is its own (no box alignment); "first" gives it the detection's
            # role: the full first level and the others' switch margin to beat.
            first.insert(0 if cfg.crop_start == "first" else len(first), ("crop", crop.r, crop.t))
        coarse = [(name, *self.level(r, t, crops[0], intr, cfg.blur[0],
                                     cfg.iterations[0] if k == 0 else cfg.alternative_iterations))
                  for k, (name, r, t) in enumerate(first)]
        # A start whose coarse level ended on the detection's own pose adds only time from here.
        coarse = coarse[:1] + [c for c in coarse[1:] if rotation_error_deg(c[1], coarse[0][1]) > SAME_POSE_DEG]
        # The detection's own start goes on, and the best others if they come close: a
        # look-alike can win on the coarse level and lose once the details show.
        finalists = coarse[:1] + [c for c in sorted(coarse[1:], key=lambda c: -c[3].score)[:cfg.finalists]
                                  if c[3].score >= coarse[0][3].score - cfg.finalist_margin]
        best, candidates = None, []
        for name, r, t, ev in finalists:
            r, t, ev = self.finer_levels(r, t, ev, crops[1:], intr)
            candidates.append(self.candidate(name, r, t, ev, intr))
            # Another start replaces the detection's only by `switch_margin`: front / back
            # look-alikes score alike, and the detector is right more often than not.
            if best is None or ev.score > best[3].score + cfg.switch_margin:
                best = (name, r, t, ev)
        name, r, t, ev = best
        r0, t0 = detection_pose(det, intr)  # the unrefined pose, before any alignment
        start_ev = self.evaluate(r0, t0, crops[-1], intr, cfg.blur[-1], jacobian=False)
        start_score, end_score = start_ev.score, ev.score
        keep = end_score > start_score + cfg.min_gain
        if not keep:
            r, t = r0, t0
        box = self.silhouette_box(r, t, intr, det["bbox"]) if keep and cfg.refit_box else None
        return Refined(r, t, Rt_to_pose(r, t, intr), keep, end_score if keep else start_score, start_score,
                       name if keep else "detection", time.perf_counter() - started,
                       {"start": self.candidate("unrefined", r0, t0, start_ev, intr),
                        "end": ev.scores, "candidates": candidates}, matched, box, crop)

    def crop_start(self, image: np.ndarray, det: dict, intr: Intrinsics):
        """The crop pose model's pose for a detection in a float image in [0, 1], or None (no
        model, `crop_start` none, or PnP found none)."""
        if self.crop_pose is None or self.cfg.crop_start == "none":
            return None
        return self.crop_pose.pose(np.round(image * 255.0).astype(np.uint8), det["bbox"], intr)

    def silhouette_box(self, r, t, intr: Intrinsics, box) -> list | None:
        """[x, y, w, h] (pixel edges) of the NerfTree's silhouette (alpha > 0.5) at pose (R, t),
        rendered at every pixel of a window about `box` (grown by its size on each side, clipped
        to the image: the refined outline lies near the detector's box); None if nothing shows."""
        bounds = crop_bounds(box, 1.0, intr.width, intr.height)
        if bounds is None:
            return None
        x0, y0, x1, y1 = bounds
        uu, vv = np.meshgrid(np.arange(x0, x1) + 0.5, np.arange(y0, y1) + 0.5)
        o, d, _, _ = object_rays(r, t, Crop(uu, vv, None, np.zeros(uu.shape, bool)), intr)
        alpha = self.renderer.render_rays(torch.from_numpy(o).float(), torch.from_numpy(d).float(), BLACK)["alpha"]
        found = mask_to_box(alpha.numpy().reshape(uu.shape) > 0.5)
        return None if found is None else [found[0] + x0, found[1] + y0, found[2], found[3]]

    @staticmethod
    def candidate(name: str, r, t, ev: Evaluation, intr: Intrinsics) -> dict:
        """A refined candidate as the result records it: its start, pose (theta, phi, R, t) and every
        score at the finest level."""
        pose = Rt_to_pose(r, t, intr)
        return {"start": name, "theta": float(pose["theta"]), "phi": float(pose["phi"]),
                "R": np.round(r, 6).reshape(-1).tolist(), "t": np.round(t, 6).tolist(), **ev.scores}


    def refine_image_results(self, image: np.ndarray, results: list[dict], intr: Intrinsics) -> list[dict]:
        """One image's COCO results (uint8 RGB image; results best first): the best one refined, as
        a result with the pose fields of `Refined`. A detection that cannot be refined (its box
        leaves no crop) comes back unrefined, flagged."""
        if not results:
            return []
        best = results[0]
        out = self.refine(image.astype(np.float64) / 255.0, best, intr)
        if out is None:
            r, t = detection_pose(best, intr)
            return [{**best, "R": r.reshape(-1).tolist(), "t": t.tolist(), "refined": False,
                     "refine_error": "the box leaves no crop in the image"}]
        extra = {"detector_bbox": best["bbox"]} if out.box is not None else {}
        return [{**best, **out.as_result(), **extra}]
