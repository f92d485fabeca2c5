"""Render-and-compare refinement on a toy NerfTree: back to the truth from a perturbed start,
on white and pasted on a background; the keep-unrefined rule; bad boxes; the CLI's checks."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import torch

from drwlc.cli import parser as cli
from drwlc.geometry.intrinsics import Intrinsics
from drwlc.geometry.pose6d import Rt_to_pose, pose_to_Rt, rotation_error_deg
from drwlc.geometry.viewpoint import angle_error
from drwlc.nerf.occupancy import OccupancyGrid
from drwlc.nerf.render import Renderer, SamplingConfig
from drwlc.nerf.sh import rgb_to_sh_dc
from drwlc.nerf.tree import NerfTree
from drwlc.refine import RefineConfig, Refiner
from drwlc.refine.refiner import starts
from drwlc.refine.render import render_pose

INTR = Intrinsics.from_fov(64, 40.0)
TRUTH = dict(theta=40.0, phi=25.0, gamma=1.1, roll=0.0, u=33.0, v=31.0)
QUADRANTS = np.array([[0.9, 0.15, 0.1], [0.1, 0.7, 0.2], [0.15, 0.2, 0.9], [0.95, 0.8, 0.1]])


class ToyBlock:
    """A block whose four quadrants (about z) are red, green, blue and yellow: no symmetry."""

    aabb = torch.tensor([[-0.25, -0.25, -0.25], [0.25, 0.25, 0.25]])
    half = torch.tensor([0.2, 0.12, 0.08])

    def density(self, x):
        inside = torch.sigmoid((self.half - x.abs()).min(-1).values / 0.006)
        return 300.0 * inside

    def query(self, x):
        q = (x[:, 0] > 0).long() * 2 + (x[:, 1] > 0).long()
        stripe = 0.25 * (torch.sin(x[:, 2] * 60.0) > 0).float()[:, None]  # texture along z
        colour = torch.as_tensor(QUADRANTS, dtype=torch.float32)[q] * (1.0 - stripe) + stripe * 0.95
        return self.density(x), rgb_to_sh_dc(colour.clamp(0.02, 0.98))


def block_renderer(background=(1.0, 1.0, 1.0)) -> Renderer:
    """The toy block baked into a NerfTree, rendered on `background` (None: the renderer's default)."""
    occ = OccupancyGrid(ToyBlock.aabb, 20)
    occ.mask = (occ.centres().abs() < ToyBlock.half + occ.voxel).all(-1).reshape(occ.res)
    tree = NerfTree.bake(ToyBlock(), occ, 3)
    return Renderer(tree, tree.occupancy, SamplingConfig(step=float(occ.voxel.min()), max_pivots=2),
                    background=background)


@pytest.fixture(scope="module")
def renderer():
    return block_renderer()


def truth_pose():
    t = TRUTH
    return pose_to_Rt(t["theta"], t["phi"], t["gamma"], t["roll"], t["u"], t["v"], INTR)


def picture(renderer, background: np.ndarray | None = None) -> tuple[np.ndarray, list[float]]:
    """The toy at the true pose over a background (white by default), uint8, and its box."""
    rgb, alpha = render_pose(renderer, *truth_pose(), INTR)
    bg = np.ones((64, 64, 3)) if background is None else background
    image = np.clip(rgb + (1.0 - alpha[..., None]) * bg, 0, 1)
    ys, xs = np.nonzero(alpha > 0.5)
    box = [float(xs.min()), float(ys.min()), float(xs.max() + 1 - xs.min()), float(ys.max() + 1 - ys.min())]
    return (image * 255).round().astype(np.uint8), box


def detection(box, dtheta=9.0, dphi=-7.0, gamma_scale=1.03, shift=(2.0, -1.5)):
    """A detection as DETR-DR gives it: the regression's viewpoint off by a few degrees, its
    box a few pixels off (the box centre is where refinement starts)."""
    x, y, w, h = box
    return {"image_id": 1, "category_id": 1, "score": 0.9, "bbox": [x + shift[0], y + shift[1], w, h],
            "theta": TRUTH["theta"] + dtheta, "phi": TRUTH["phi"] + dphi, "gamma": TRUTH["gamma"] * gamma_scale}


def config(**changes) -> RefineConfig:
    return dataclasses.replace(RefineConfig(), rays=[300, 900], iterations=[8, 8], **changes)


def errors(out) -> tuple[float, float, float]:
    r, _ = truth_pose()
    pose = Rt_to_pose(out.r, out.t, INTR)
    return (float(rotation_error_deg(out.r, r)), float(angle_error(pose["theta"], TRUTH["theta"])),
            abs(float(pose["phi"]) - TRUTH["phi"]))


@pytest.mark.parametrize("dtheta, dphi", [(9.0, -7.0), (-6.0, 5.0)])
def test_refinement_returns_to_the_truth_on_white(renderer, dtheta, dphi):
    image, box = picture(renderer)
    out = Refiner(renderer, config()).refine(image / 255.0, detection(box, dtheta, dphi), INTR)
    rot, dth, dph = errors(out)
    assert out.refined and out.score > out.start_score
    assert rot < 0.5 and dth < 0.5 and dph < 0.5, (rot, dth, dph)
    assert abs(float(out.pose["gamma"]) / TRUTH["gamma"] - 1.0) < 0.01


@pytest.fixture(scope="module")
def room_photo():
    """A photo of a random pybullet room, as the backgrounds stage makes them."""
    from drwlc.capture.config import DEFAULT_OBJECT
    from drwlc.geometry.viewpoint import camera_position, look_at_c2w
    from drwlc.sim.rooms import SceneBuilder, hide_object
    from drwlc.sim.simulator import Simulator

    rng = np.random.default_rng(8)
    with Simulator(DEFAULT_OBJECT) as sim:
        hide_object(sim)
        lighting = SceneBuilder(sim).build_room(rng)
        target = np.array([0.4, -0.3, 0.2])
        eye = target + camera_position(35.0, 30.0, 1.6)
        return sim.render_world(look_at_c2w(eye, target), 96, 40.0, lighting)["rgb"]


def test_refinement_returns_to_the_truth_pasted_on_a_background(renderer, room_photo):
    from drwlc.check.backgrounds import background_crop

    rng = np.random.default_rng(0)
    crops = [background_crop(room_photo, 64, rng, 0.4).astype(np.float64) / 255.0 for _ in range(20)]
    texture = [np.abs(np.diff(c, axis=0)).mean() + np.abs(np.diff(c, axis=1)).mean() for c in crops]
    background = crops[int(np.argmax(texture))]  # the busiest of the room's crops, furniture in it
    image, box = picture(renderer, background)
    out = Refiner(renderer, config()).refine(image / 255.0, detection(box, 8.0, 6.0), INTR)
    rot, dth, dph = errors(out)
    assert out.refined and rot < 0.5 and dth < 0.5 and dph < 0.5, (rot, dth, dph)


def test_a_refinement_that_does_not_beat_the_start_keeps_the_start(renderer):
    image, box = picture(renderer)
    det = detection(box)
    out = Refiner(renderer, config(min_gain=2.0)).refine(image / 255.0, det, INTR)  # no score beats 2
    assert not out.refined and out.start == "detection"
    start_r, start_t = pose_to_Rt(det["theta"], det["phi"], det["gamma"], 0.0, det["bbox"][0] + det["bbox"][2] / 2,
                                  det["bbox"][1] + det["bbox"][3] / 2, INTR)
    assert np.allclose(out.r, start_r) and np.allclose(out.t, start_t)
    assert out.score == out.start_score


def test_a_box_outside_the_image_comes_back_unrefined_and_flagged(renderer):
    image, box = picture(renderer)
    refiner = Refiner(renderer, config())
    for bad in ([100.0, 100.0, 10.0, 10.0], [10.0, 10.0, 0.0, 5.0]):
        det = {**detection(box), "bbox": bad}
        assert refiner.refine(image / 255.0, det, INTR) is None
        (out,) = refiner.refine_image_results(image, [det], INTR)
        assert out["refined"] is False and "no crop" in out["refine_error"] and len(out["R"]) == 9


def test_two_workers_refine_as_one_process_does_in_order(renderer):
    from drwlc.refine.parallel import refine_images

    image, box = picture(renderer)
    items = [(image, [detection(box, dtheta, dphi)], INTR) for dtheta, dphi in ((9.0, -7.0), (-6.0, 4.0), (3.0, 8.0))]
    items.append((image, [], INTR))  # an image without a detection gives no result
    refiner = Refiner(renderer, config())
    one = refine_images(refiner, items, workers=1)
    two = refine_images(refiner, items, workers=2)
    def untimed(runs):
        return [[{k: v for k, v in r.items() if k != "refine_seconds"} for r in results] for results, _ in runs]

    assert untimed(two) == untimed(one)
    assert [len(results) for results, _ in one] == [1, 1, 1, 0]
    assert len({tuple(results[0]["R"]) for results, _ in one[:3]}) == 3  # three starts, three refinements
    assert all(seconds > 0 for _, seconds in two)


def test_detect_refine_needs_a_nerf(tmp_path, capsys):
    status = cli.main(["detect", str(tmp_path), "--model", str(tmp_path / "m.pt"), "--refine"])
    err = capsys.readouterr().err.strip().splitlines()
    assert status == 2 and len(err) == 1 and "--refine needs --nerf" in err[0]


def test_a_nerf_of_another_capture_is_refused(tmp_path):
    import json
    import types

    from drwlc.core.errors import InputError
    from drwlc.refine import check_nerf

    (tmp_path / "meta.json").write_text(json.dumps({"sampling": {}, "nerf_id": "aaaa"}))
    check_nerf(types.SimpleNamespace(meta={"nerf_id": "aaaa"}), tmp_path)   # the same NeRF: fine
    check_nerf(types.SimpleNamespace(meta={}), tmp_path)                     # no id: taken on trust
    with pytest.raises(InputError, match="not the one the model was trained from"):
        check_nerf(types.SimpleNamespace(meta={"nerf_id": "bbbb"}), tmp_path)


def test_a_wrong_first_hypothesis_and_a_right_second_one_refine_to_the_truth(renderer):
    image, box = picture(renderer)
    wrong = detection(box, dtheta=100.0, dphi=10.0)
    right = {"theta": TRUTH["theta"] + 6.0, "phi": TRUTH["phi"] - 4.0, "gamma": TRUTH["gamma"] * 1.02, "p": 0.3}
    det = {**wrong, "hypotheses": [{k: wrong[k] for k in ("theta", "phi", "gamma")} | {"p": 0.4}, right]}
    cfg = config()
    out = Refiner(renderer, cfg).refine(image / 255.0, det, INTR)
    rot, dth, dph = errors(out)
    assert out.refined and out.start == "hypothesis 2"
    assert rot < 0.5 and dth < 0.5 and dph < 0.5, (rot, dth, dph)
    # The second hypothesis is what rescued it: without it the detection's wrong pose is the only start.
    names = lambda c: [name for name, *_ in starts(det, INTR, c)]  # noqa: E731
    assert names(cfg) == ["detection", "hypothesis 2"]
    assert names(dataclasses.replace(cfg, hypothesis_starts=0)) == ["detection"]


def test_refit_box_gives_a_kept_pose_its_silhouettes_box_and_keeps_the_detectors(renderer):
    image, box = picture(renderer)
    x, y, w, h = box
    loose = {**detection(box), "bbox": [x - 3.0, y + 2.0, w * 1.3, h * 1.25]}  # shifted and a third too big
    plain = Refiner(renderer, config(refit_box=False)).refine_image_results(image, [loose], INTR)[0]
    refit = Refiner(renderer, config(refit_box=True)).refine_image_results(image, [loose], INTR)[0]
    assert plain["bbox"] == loose["bbox"] and "detector_bbox" not in plain
    assert refit["refined"] and refit["detector_bbox"] == loose["bbox"]
    assert np.allclose(refit["bbox"], box, atol=1.0)  # the true silhouette's box, to a pixel
    assert np.allclose(refit["R"], plain["R"])       # the pose is the same either way
