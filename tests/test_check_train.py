"""The Checking loop on a toy NerfTree: the tree stays frozen, each branch gets its own data,
runs resume, bad parameters are refused."""

from __future__ import annotations

import re

import numpy as np
import pytest
import torch
from detr_toys import write_learn_checkpoint

from drwlc.check.config import CheckConfig
from drwlc.check.criterion import CheckCriterion, CheckTargets
from drwlc.check.train import train_check
from drwlc.check.views import RenderPool, refresh_steps
from drwlc.core.config import from_params
from drwlc.core.errors import InputError
from drwlc.detr.config import MatcherConfig
from drwlc.detr.inference import load_model
from drwlc.detr.matcher import HungarianMatcher
from drwlc.detr.model import DETRDR
from drwlc.nerf.occupancy import OccupancyGrid
from drwlc.nerf.render import Renderer, SamplingConfig
from drwlc.nerf.sh import rgb_to_sh_dc
from drwlc.nerf.tree import NerfTree

TINY_MODEL = {"input_size": 48, "channels": [8, 16, 16, 32], "d_model": 32, "nhead": 4, "ffn_dim": 64,
              "num_queries": 4, "enc_layers": 1, "dec_layers": 1, "gamma_ref": 1.3}
SIZE, FOV, RADIUS = 48, 40.0, 1.3


class ToyCar:
    """A box, red at +x and blue at -x, so the azimuth shows in the image."""

    aabb = torch.tensor([[-0.25, -0.25, -0.25], [0.25, 0.25, 0.25]])
    half = torch.tensor([0.2, 0.1, 0.08])

    def density(self, x):
        return (x.abs() < self.half).all(-1).float() * 100.0

    def query(self, x):
        colour = torch.where(x[:, :1] > 0, torch.tensor([[0.9, 0.1, 0.1]]), torch.tensor([[0.1, 0.2, 0.9]]))
        return self.density(x), rgb_to_sh_dc(colour)


def toy_tree_renderer() -> Renderer:
    """A NerfTree baked from `ToyCar`, behind the renderer every stage uses."""
    occ = OccupancyGrid(ToyCar.aabb, 10)
    occ.mask = (occ.centres().abs() < ToyCar.half + occ.voxel).all(-1).reshape(occ.res)
    tree = NerfTree.bake(ToyCar(), occ, 2)
    return Renderer(tree, tree.occupancy, SamplingConfig(step=0.02, max_pivots=2), background=(1, 1, 1))


@pytest.fixture(scope="module")
def tree_renderer():
    return toy_tree_renderer()


@pytest.fixture(scope="module")
def learn_model(tmp_path_factory):
    path = tmp_path_factory.mktemp("learn") / "model.pt"
    write_learn_checkpoint(path, TINY_MODEL)
    return path


def backgrounds():
    return [np.random.default_rng(i).integers(0, 255, (60, 80, 3), dtype=np.uint8) for i in range(3)]


def small_config(**over) -> CheckConfig:
    base = {"steps": 4, "R": 24, "pool_size": 8, "render_batch": 8, "pose_batch": 3, "composite_batch": 3,
            "log_every": 2, "checkpoint_every": 2, "warmup_steps": 1, "lr": 1e-4}
    return from_params(CheckConfig, {**base, **over}, "check")


def tree_tensors(renderer):
    t = renderer.field
    return [t.sigma_pool.clone(), t.sh_pool.clone(), t.brick_index.clone(), t.occupancy.mask.clone()]


def test_nerftree_is_frozen_and_model_trains(tree_renderer, learn_model, tmp_path):
    before = tree_tensors(tree_renderer)
    assert tree_renderer.parameters() == []
    out = tmp_path / "check.pt"
    summary = train_check(small_config(), learn_model, tree_renderer, backgrounds(), out, SIZE, FOV, RADIUS,
                          progress=False)
    for a, b in zip(before, tree_tensors(tree_renderer)):
        assert torch.equal(a, b)
    assert summary["step"] == 4 and summary["rendered_views"] == 24
    assert 0 < summary["render_share"] < 1
    trained = load_model(out)
    initial = load_model(learn_model)
    changed = [n for (n, a), (_, b) in zip(trained.state_dict().items(), initial.state_dict().items())
               if not torch.equal(a, b)]
    assert changed, "check did not change the model"


def test_resume_continues_from_the_checkpoint(tree_renderer, learn_model, tmp_path):
    out = tmp_path / "check.pt"
    first = train_check(small_config(), learn_model, tree_renderer, backgrounds(), out, SIZE, FOV, RADIUS,
                        progress=False, stop_at=2)
    assert first["step"] == 2
    second = train_check(small_config(), learn_model, tree_renderer, backgrounds(), out, SIZE, FOV, RADIUS,
                         progress=False)
    assert second["resumed_from"] == 2 and second["step"] == 4
    done = train_check(small_config(), learn_model, tree_renderer, backgrounds(), out, SIZE, FOV, RADIUS,
                       progress=False)
    assert done["resumed_from"] == 4 and done["weights_sha256"] == second["weights_sha256"]
    # A shorter run starts again rather than return the longer run's model.
    shorter = train_check(small_config(steps=2), learn_model, tree_renderer, backgrounds(), out, SIZE, FOV,
                          RADIUS, progress=False)
    assert shorter["resumed_from"] == 0 and shorter["step"] == 2
    assert shorter["weights_sha256"] != second["weights_sha256"]


def test_other_parameters_start_again(tree_renderer, learn_model, tmp_path, capsys):
    out = tmp_path / "check.pt"
    train_check(small_config(), learn_model, tree_renderer, backgrounds(), out, SIZE, FOV, RADIUS,
                progress=False, stop_at=2)
    again = train_check(small_config(lr=3e-4), learn_model, tree_renderer, backgrounds(), out, SIZE, FOV, RADIUS,
                        progress=False, stop_at=2)
    assert again["resumed_from"] == 0
    assert "check.lr=0.0001 (now 0.0003)" in capsys.readouterr().err


def test_each_branch_trains_on_its_own_data():
    torch.manual_seed(0)
    model = DETRDR.from_config(TINY_MODEL)
    # The paper's split: renders train pose only, composites detection only.
    crit = CheckCriterion(small_config(render_detection=False, composite_pose=False), 1,
                          HungarianMatcher.from_config(MatcherConfig()), RADIUS)
    target = {"labels": torch.zeros(1, dtype=torch.int64), "boxes": torch.tensor([[0.5, 0.5, 0.3, 0.2]]),
              "pose": torch.tensor([[10.0, 30.0, 1.3]])}
    images = torch.rand(2, 3, 48, 48)

    def grads(pose_count, pose_targets, composite_targets):
        model.zero_grad(set_to_none=True)
        crit(model(images[:pose_count + len(composite_targets)]),
             CheckTargets(pose_count, pose_targets, composite_targets))["loss"].backward()
        norm = lambda m: sum(float(p.grad.abs().sum()) for p in m.parameters() if p.grad is not None)  # noqa: E731
        return norm(model.pose_head), norm(model.class_head) + norm(model.box_head)

    pose_only = grads(1, [target], [])
    assert pose_only[0] > 0 and pose_only[1] == 0
    detection_only = grads(0, [], [target])
    assert detection_only[0] == 0 and detection_only[1] > 0
    # With composite_pose the composites train the pose branches as well.
    crit = CheckCriterion(small_config(render_detection=False, composite_pose=True), 1,
                          HungarianMatcher.from_config(MatcherConfig()), RADIUS)
    both = grads(0, [], [target])
    assert both[0] > 0 and both[1] > 0


def test_pool_renders_R_views_in_batches(tree_renderer):
    pool = RenderPool(tree_renderer, SIZE, FOV, (1.1, 1.5), pool_size=8, render_batch=4, seed=0)
    pool.fill()
    assert pool.rendered == 8 and len(pool) == 8
    steps = refresh_steps(10, 4)
    assert len(steps) == 4 and min(steps) == 0 and max(steps) < 10
    for _ in steps:
        pool.render_chunk()
    assert pool.rendered == 24 and len(pool) == 8
    assert len(pool.usable()) == 8  # the toy is in view from every direction at these distances
    assert np.all((pool.viewpoints[:, 1] >= 0) & (pool.viewpoints[:, 1] <= 90))


@pytest.mark.parametrize("over, message", [
    ({"composite": {"scale": [2.0, 1.0]}}, "check.composite.scale=[2.0, 1.0] has min > max"),
    ({"R": 4}, "check.R=4 is smaller than check.pool_size=8"),
    ({"gamma_range": [2.0, 1.0]}, "check.gamma_range=[2.0, 1.0] has min > max"),
    ({"steps_": 1}, "check.steps_ is not a known parameter"),
    ({"composite": {"mask": "edges"}}, "check.composite.mask='edges' must be one of morphology, alpha"),
])
def test_bad_parameters_are_named(over, message):
    with pytest.raises(InputError, match=re.escape(message)):
        small_config(**over)


def test_killed_between_checkpoints_resumes_bit_for_bit(tree_renderer, learn_model, tmp_path, monkeypatch):
    """A run stopped at step 5 (last checkpoint at 4) and resumed ends where an uninterrupted
    run ends: the pool (which chunk in which slot, the Rects earlier weights predicted), the
    counters and every random stream come back from the checkpoint."""
    import drwlc.training.trainer as check_train  # the one loop writes every checkpoint

    # Two chunks in the pool and a refresh every step: a pool rebuilt in another order, or its
    # Rects predicted again by the resumed weights, would change the batches.
    cfg = small_config(steps=6, R=32, pool_size=8, render_batch=4, checkpoint_every=2, log_every=1)
    run = lambda path, **kw: train_check(cfg, learn_model, tree_renderer, backgrounds(), path, SIZE, FOV,  # noqa: E731
                                         RADIUS, progress=False, **kw)
    straight = run(tmp_path / "a.pt")
    assert run(tmp_path / "again.pt")["weights_sha256"] == straight["weights_sha256"]
    assert (tmp_path / "again.pt").read_bytes() == (tmp_path / "a.pt").read_bytes()  # no timings inside

    class Killed(Exception):
        pass

    real_save = check_train.save_checkpoint

    def save_or_die(path, state):
        if state["step"] == 5:
            raise Killed  # as kill -9 after step 5: its work is lost, the checkpoint is step 4's
        real_save(path, state)

    monkeypatch.setattr(check_train, "save_checkpoint", save_or_die)
    with pytest.raises(Killed):
        run(tmp_path / "b.pt", stop_at=5)
    monkeypatch.setattr(check_train, "save_checkpoint", real_save)
    resumed = run(tmp_path / "b.pt")
    assert resumed["resumed_from"] == 4 and resumed["step"] == 6
    assert resumed["weights_sha256"] == straight["weights_sha256"]
    assert resumed["rendered_views"] == straight["rendered_views"] == 32
    assert resumed["loss"] == straight["loss"]
    assert (tmp_path / "b.pt").read_bytes() == (tmp_path / "a.pt").read_bytes()


def test_finished_checkpoint_trains_again_for_the_stage(tree_renderer, learn_model, tmp_path, capsys):
    """`dvc repro -f`: the stage does not resume a finished run (it would train nothing and write
    no curves); it trains again, to the same weights."""
    out = tmp_path / "check.pt"
    first = train_check(small_config(), learn_model, tree_renderer, backgrounds(), out, SIZE, FOV, RADIUS,
                        progress=False)
    capsys.readouterr()
    again = train_check(small_config(), learn_model, tree_renderer, backgrounds(), out, SIZE, FOV, RADIUS,
                        progress=False, live_dir=tmp_path / "live", resume_finished=False)
    assert again["resumed_from"] == 0 and again["step"] == 4 and "loss" in again
    assert again["weights_sha256"] == first["weights_sha256"]
    assert "a finished run" in capsys.readouterr().err
    assert (tmp_path / "live" / "plots" / "metrics" / "train" / "loss.tsv").is_file()


def test_checkpoint_of_other_backgrounds_or_steps_is_not_resumed(tree_renderer, learn_model, tmp_path, capsys):
    out = tmp_path / "check.pt"
    train_check(small_config(), learn_model, tree_renderer, backgrounds(), out, SIZE, FOV, RADIUS,
                progress=False, stop_at=2)
    capsys.readouterr()
    other = [np.flip(b, 1).copy() for b in backgrounds()]
    again = train_check(small_config(), learn_model, tree_renderer, other, out, SIZE, FOV, RADIUS,
                        progress=False, stop_at=2)
    assert again["resumed_from"] == 0
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "backgrounds" in err[0] and "training from scratch" in err[0]
    # The schedule and the refreshes follow `steps`: a run of other steps is another run.
    longer = train_check(small_config(steps=6), learn_model, tree_renderer, other, out, SIZE, FOV, RADIUS,
                         progress=False, stop_at=2)
    assert longer["resumed_from"] == 0 and "check.steps=4 (now 6)" in capsys.readouterr().err


def test_a_share_of_the_composites_are_negatives_with_nothing_to_find(tree_renderer):
    from drwlc.check.train import composite_items

    pool = RenderPool(tree_renderer, SIZE, FOV, (RADIUS, RADIUS), pool_size=4, render_batch=4, seed=0)
    pool.fill()
    pool.rects[:] = pool.boxes  # Rect: the renders' own boxes (no model needed)
    cfg = small_config(composite={"empty": 0.5, "objects": [1, 1]})
    _, targets = composite_items(pool, backgrounds(), 40, np.random.default_rng(0), cfg, 32)
    counts = [len(t["labels"]) for t in targets]
    assert 8 <= counts.count(0) <= 32 and max(counts) == 1  # about half, the others one object each
    none = small_config(composite={"empty": 0.0, "objects": [1, 1]})
    _, targets = composite_items(pool, backgrounds(), 20, np.random.default_rng(0), none, 32)
    assert sum(len(t["labels"]) == 0 for t in targets) <= 2  # only objects hidden by the border


def test_a_letterboxed_composite_keeps_the_boxes_of_what_stays_visible():
    from drwlc.check.train import letterboxed
    from drwlc.geometry.boxes import mask_to_box

    canvas = np.full((40, 40, 3), 90, np.uint8)
    masks = [np.zeros((40, 40), bool) for _ in range(2)]
    masks[0][5:15, 5:30], masks[1][30:38, 2:6] = True, True
    for seed in range(20):
        out, boxes, kept = letterboxed(canvas, masks, ["a", "b"], np.random.default_rng(seed), 4)
        assert out.shape == canvas.shape and len(boxes) == len(kept) and set(kept) <= {"a", "b"}
        grey = (out == 90).all(-1)
        assert grey.any() and ((out == 255).all(-1) | grey).all()  # the crop, and white bars
        for box in boxes:
            x, y, w, h = (int(v) for v in box)
            assert grey[y:y + h, x:x + w].all()  # inside the crop, on the image
        assert mask_to_box(grey) is not None
