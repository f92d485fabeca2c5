"""The training core: the schedule, the resume policy, the guarded step, checkpoint files."""

from __future__ import annotations

import math

import pytest
import torch

from drwlc.core.errors import InputError
from drwlc.training.checkpoint import first_difference, read_checkpoint, resume_reason, resume_state, save_checkpoint
from drwlc.training.schedule import Schedule, ramp_to_one, released_ramp
from drwlc.training.step import NonFiniteLossError, optimiser_step


def test_warmup_then_cosine_to_the_floor():
    s = Schedule(steps=100, warmup_steps=10, min_ratio=0.1)
    assert s.rate(1e-3, 0) == pytest.approx(1e-4)       # 1 / warmup of the base rate
    assert s.rate(1e-3, 9) == pytest.approx(1e-3)
    assert s.rate(1e-3, 10) == pytest.approx(1e-3)      # the cosine starts at the base rate
    assert s.rate(1e-3, 55) == pytest.approx(1e-4 + 0.9e-3 * 0.5)  # half way: the mean of base and floor
    assert s.rate(1e-3, 100) == pytest.approx(1e-4) and s.rate(1e-3, 500) == pytest.approx(1e-4)
    rates = [s.rate(1.0, k) for k in range(10, 101)]
    assert all(a >= b for a, b in zip(rates, rates[1:]))  # never rises after the warm-up


def test_ramp_to_one_rises_from_its_start_then_holds():
    assert [ramp_to_one(s, 100, 0.2, 0.5) for s in (0, 25, 50, 99)] == pytest.approx([0.2, 0.6, 1.0, 1.0])
    assert ramp_to_one(80, 100, 0.1, 0.0) == 0.1


def test_released_ramp_holds_until_the_gate_opens_then_rises():
    assert released_ramp(90, 100, 0.1, 0.5, None) == 0.1
    assert [released_ramp(s, 100, 0.2, 0.5, 20) for s in (20, 45, 70, 99)] == pytest.approx([0.2, 0.6, 1.0, 1.0])
    assert released_ramp(20, 100, 0.2, 0.0, 20) == 1.0


def test_exponential_decay_and_groups():
    s = Schedule(steps=100, min_ratio=0.1, shape="exponential")
    assert s.rate(0.03, 0) == pytest.approx(0.03)
    assert s.rate(0.03, 50) == pytest.approx(0.03 * math.sqrt(0.1))
    assert s.rate(0.03, 100) == pytest.approx(0.003)
    opt = torch.optim.SGD([{"params": [torch.zeros(1, requires_grad=True)], "lr": 1.0},
                           {"params": [torch.zeros(1, requires_grad=True)], "lr": 2.0}])
    first = s.apply(opt, [0.5, 0.25], 100)
    assert first == pytest.approx(0.05) and opt.param_groups[1]["lr"] == pytest.approx(0.025)
    with pytest.raises(ValueError, match="shape"):
        Schedule(steps=1, shape="step")


def test_resume_policy_is_one_rule():
    state = {"config": {"lr": 1e-3, "steps": 10, "threads": 1, "model": {"d": 16}}, "fingerprint": "abc", "step": 10}
    same = {"lr": 1e-3, "steps": 20, "threads": 2, "model": {"d": 16}}
    execution = ("steps", "threads")
    assert resume_reason(state, same, "abc", 20, "learn", execution) is None       # more steps continue
    assert resume_reason(state, {**same, "lr": 2e-3}, "abc", 20, "learn", execution) == "learn.lr=0.001 (now 0.002)"
    assert resume_reason(state, {**same, "model": {"d": 32}}, "abc", 20, "learn", execution) == \
        "learn.model.d=16 (now 32)"
    assert resume_reason(state, same, "xyz", 20, "learn", execution, data="other labels") == "other labels"
    assert resume_reason(state, same, "abc", 5, "learn", execution) == "10 steps (now learn.steps=5)"
    assert first_difference({"a": {"b": 1}}, {"a": {"b": 1}}, "x") is None


def test_resume_state_reads_only_what_it_continues(tmp_path, capsys):
    path = tmp_path / "ck.pt"
    assert resume_state(path, "f/1", {}, "d", 1, "check", ()) is None            # nothing there
    save_checkpoint(path, {"format": "f/1", "config": {"lr": 1.0}, "fingerprint": "d", "step": 1})
    assert resume_state(path, "f/1", {"lr": 1.0}, "d", 1, "check", ())["step"] == 1
    assert resume_state(path, "f/1", {"lr": 2.0}, "d", 1, "check", ()) is None
    assert "check.lr=1.0 (now 2.0); training from scratch" in capsys.readouterr().err
    path.write_bytes(b"garbage")
    assert resume_state(path, "f/1", {"lr": 1.0}, "d", 1, "check", ()) is None
    assert "does not read back" in capsys.readouterr().err


def test_checkpoints_are_format_checked_and_written_atomically(tmp_path):
    path = tmp_path / "x.pt"
    save_checkpoint(path, {"format": "a/1", "step": 3})
    assert read_checkpoint(path, ("a/1", "a/2"))["step"] == 3
    with pytest.raises(InputError, match="x.pt: not a checkpoint \\(format b/1\\)"):
        read_checkpoint(path, "b/1")
    with pytest.raises(InputError, match="nope.pt: checkpoint not found"):
        read_checkpoint(tmp_path / "nope.pt", "a/1")
    assert [p.name for p in tmp_path.iterdir()] == ["x.pt"]  # no temporary file left


def test_guarded_step_updates_nothing_on_a_bad_loss():
    w = torch.nn.Parameter(torch.ones(2))
    opt = torch.optim.SGD([w], lr=0.1)
    loss = (w * torch.tensor([1.0, 2.0])).sum()
    optimiser_step(loss, opt, [w], 0.0, {"loss": float(loss.detach())}, "learn", 1, "nothing written")
    assert torch.allclose(w.detach(), torch.tensor([0.9, 0.8]))
    before = w.detach().clone()
    bad = (w * float("nan")).sum()
    with pytest.raises(NonFiniteLossError, match=r"learn: loss is not finite at step 7 \(loss=nan\); nothing written"):
        optimiser_step(bad, opt, [w], 0.0, {"loss": float(bad.detach())}, "learn", 7, "nothing written")
    assert torch.equal(w.detach(), before)
    inf_grad = (w * torch.tensor([float("inf"), 0.0])).sum() * 0 + w.sum() * 1e39
    with pytest.raises(NonFiniteLossError, match="gradient is not finite at step 8"):
        optimiser_step(inf_grad, opt, [w], 1.0, {"loss": 0.0}, "check", 8, "kept")
    assert torch.equal(w.detach(), before)
    # Clipping: the update is capped at grad_clip.
    big = (w * 100.0).sum()
    optimiser_step(big, opt, [w], 1.0, {"loss": 1.0}, "learn", 9, "x")
    assert float((w.detach() - before).norm()) == pytest.approx(0.1, rel=1e-4)
