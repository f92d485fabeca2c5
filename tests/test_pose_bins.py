"""The binned viewpoint head: soft labels round the seam, bin encoding at the edges, top-K
hypotheses, bad params and checkpoints, and a problem ambiguous between theta and theta + 180
that the bins keep both modes of where the regression answers neither."""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch
from detr_toys import write_learn_checkpoint

from drwlc.cli import parser as cli
from drwlc.core.config import from_params
from drwlc.core.errors import InputError
from drwlc.core.io import write_png
from drwlc.detr.config import LearnConfig
from drwlc.detr.inference import load_model, predict
from drwlc.detr.onnx import export_checkpoint, load_onnx
from drwlc.detr.pose import RegressPose, pose_head
from drwlc.detr.pose_bins import BinnedPose, angle_to_bin, bin_to_angle, soft_labels
from drwlc.geometry.viewpoint import angle_error
from drwlc.training.checkpoint import read_checkpoint, save_checkpoint

TINY_BINS = {"input_size": 32, "channels": [8, 8, 16], "d_model": 16, "nhead": 2, "ffn_dim": 32, "num_queries": 3,
             "enc_layers": 1, "dec_layers": 2, "gamma_ref": 1.3, "pose_head": "bins", "theta_bins": 12,
             "phi_bins": 3, "hypotheses": 3}


def test_soft_labels_wrap_at_the_seam():
    labels = soft_labels(torch.tensor([355.0, 5.0, 0.0]), 36, 360.0, True, 1.0)
    assert torch.allclose(labels.sum(-1), torch.ones(3))
    # 355 and 5 are mirror images about 0: bin i of one is bin -i of the other.
    mirror = torch.tensor([(-i) % 36 for i in range(36)])
    assert torch.allclose(labels[0], labels[1][mirror], atol=1e-6)
    assert labels[0, 0] == pytest.approx(labels[0, 35].item(), rel=1e-5)  # 355 sits between 350 and 0
    assert labels[2].argmax() == 0 and labels[2, 35] == pytest.approx(labels[2, 1].item())
    assert labels[2, 35] > 0.1  # a neighbour across the seam gets real mass
    phi = soft_labels(torch.tensor([0.0]), 9, 90.0, False, 1.0)
    assert phi[0].argmax() == 0 and phi[0, -1] < 1e-6  # phi does not wrap: 0 and 90 are far apart


@pytest.mark.parametrize("theta", [0.0, 4.999, 5.0, 5.001, 354.999, 355.0, 359.9999, 180.0, 10.0])
def test_theta_round_trips_at_bin_edges(theta):
    idx, off = angle_to_bin(torch.tensor([theta], dtype=torch.float64), 36, 360.0, True)
    assert -0.5 <= off.item() <= 0.5 and 0 <= idx.item() < 36
    back = bin_to_angle(idx, off, 36, 360.0, True)
    assert angle_error(back.item(), theta) < 1e-6


@pytest.mark.parametrize("phi", [0.0, 9.999, 10.0, 10.001, 45.0, 80.0, 89.999, 90.0])
def test_phi_round_trips_at_bin_edges(phi):
    idx, off = angle_to_bin(torch.tensor([phi], dtype=torch.float64), 9, 90.0, False)
    assert -0.5 <= off.item() <= 0.5 and 0 <= idx.item() < 9
    assert bin_to_angle(idx, off, 9, 90.0, False).item() == pytest.approx(phi, abs=1e-6)


def raw_for(code: BinnedPose, theta: float, phi: float, gamma: float) -> torch.Tensor:
    """The raw output that says (theta, phi, gamma) with certainty: one-hot logits, true offsets."""
    t_idx, t_off = angle_to_bin(torch.tensor([theta]), code.t, 360.0, True)
    p_idx, p_off = angle_to_bin(torch.tensor([phi]), code.p, 90.0, False)
    raw = torch.zeros(code.dim)
    raw[t_idx] = 20.0
    raw[code.t + t_idx] = t_off
    raw[2 * code.t + p_idx] = 20.0
    raw[2 * code.t + code.p + p_idx] = p_off
    raw[-1] = float(np.log(gamma / code.gamma_ref))
    return raw


@pytest.mark.parametrize("pose", [(0.0, 0.0, 1.3), (359.9, 90.0, 1.0), (5.0, 10.0, 1.5), (184.9, 44.9, 1.3)])
def test_decode_of_a_certain_output_is_its_pose_and_its_loss_is_small(pose):
    code = BinnedPose(36, 9, 1.0, 1.3)
    raw = raw_for(code, *pose)
    got = code.decode(raw[None])[0]
    assert angle_error(got[0].item(), pose[0]) < 1e-3 and got[1].item() == pytest.approx(pose[1], abs=1e-3)
    assert got[2].item() == pytest.approx(pose[2], rel=1e-5)
    losses = code.losses(raw[None], torch.tensor([pose]))
    assert losses["gamma"].item() < 1e-5
    # The offset's L1 is 0; the cross-entropy is the soft labels' entropy (one-hot prediction: a bit more).
    assert all(losses[k].item() < 25.0 for k in ("theta", "phi"))


def test_hypotheses_are_modes_a_bin_apart_best_first():
    code = BinnedPose(36, 9, 1.0, 1.3)
    raw = torch.zeros(1, code.dim)
    raw[0, 4], raw[0, 5], raw[0, 22] = 3.0, 2.9, 2.5   # theta bins 40 and 50 (one mode), 220
    raw[0, 2 * 36 + 3] = 3.0                           # phi bin 30-40
    hyps = code.hypotheses(raw, 3)
    assert hyps.shape == (1, 3, 4)
    theta, p = hyps[0, :, 0].tolist(), hyps[0, :, 3].tolist()
    assert theta[0] == pytest.approx(40.0) and theta[1] == pytest.approx(220.0)  # 50 suppressed by 40
    assert p == sorted(p, reverse=True)
    assert torch.allclose(hyps[0, 0, :3], code.decode(raw)[0])
    # The regression's one hypothesis is its decoded pose, with p = 1.
    reg = RegressPose(1.3)
    r = torch.tensor([[0.0, 1.0, 0.5, 0.0]])
    assert torch.allclose(reg.hypotheses(r, 5), torch.tensor([[[0.0, 45.0, 1.3, 1.0]]]))


@pytest.mark.parametrize("model, key", [({"theta_bins": 7}, "learn.model.theta_bins"),
                                        ({"phi_bins": 4}, "learn.model.phi_bins"),
                                        ({"theta_bins": 4, "phi_bins": 2, "hypotheses": 9}, "learn.model.hypotheses")])
def test_bad_bin_params_are_one_line_naming_the_param(model, key):
    with pytest.raises(InputError) as err:
        from_params(LearnConfig, {"model": model}, "learn")
    assert key in str(err.value) and "\n" not in str(err.value)


def test_a_checkpoint_whose_weights_are_the_other_head_is_one_line_exit_2(tmp_path, capsys):
    path = tmp_path / "model.pt"
    write_learn_checkpoint(path, TINY_BINS)
    state = read_checkpoint(path, "drwlc-detr-dr/1", "DETR-DR checkpoint")
    state["model_config"]["pose_head"] = "regress"   # bins weights under a regression's params
    save_checkpoint(path, state)
    with pytest.raises(InputError, match="pose_head=regress") as err:
        load_model(path)
    assert str(path) in str(err.value)
    write_png(tmp_path / "in" / "a.png", np.full((32, 32, 3), 128, np.uint8))
    assert cli.main(["detect", str(tmp_path / "in"), "--model", str(path), "--out", str(tmp_path / "p.json")]) == 2
    assert str(path) in capsys.readouterr().err and not (tmp_path / "p.json").exists()


def test_hypotheses_survive_detect_and_onnx(tmp_path):
    write_learn_checkpoint(tmp_path / "model.pt", TINY_BINS, meta={"fov_deg": 40.0, "render_size": 64})
    export_checkpoint(tmp_path / "model.pt", tmp_path / "model.onnx")
    rng = np.random.default_rng(0)
    images = [rng.integers(0, 255, (40, 70, 3), dtype=np.uint8), rng.integers(0, 255, (32, 32, 3), dtype=np.uint8)]
    a = predict(load_model(tmp_path / "model.pt"), images, score_threshold=0.0, top_k=2)
    b = predict(load_onnx(tmp_path / "model.onnx"), images, score_threshold=0.0, top_k=2)
    assert len(a) == len(b) == 4
    for ra, rb in zip(a, b):
        assert len(ra["hypotheses"]) == len(rb["hypotheses"]) == 3
        first = ra["hypotheses"][0]
        assert (first["theta"], first["phi"], first["gamma"]) == (ra["theta"], ra["phi"], ra["gamma"])
        for ha, hb in zip(ra["hypotheses"], rb["hypotheses"]):
            assert set(ha) == {"theta", "phi", "gamma", "p"}
            assert angle_error(ha["theta"], hb["theta"]) < 1e-3 and abs(ha["phi"] - hb["phi"]) < 1e-3
            assert abs(ha["p"] - hb["p"]) < 1e-4
    # detect: the hypotheses ride on each COCO result, their gamma in the camera's units as the result's.
    write_png(tmp_path / "in" / "a.png", images[0])
    for flag, model in (("--model", "model.pt"), ("--onnx", "model.onnx")):
        out = tmp_path / f"pred{flag}.json"
        assert cli.main(["detect", str(tmp_path / "in"), flag, str(tmp_path / model), "--out", str(out),
                         "--score-threshold", "0", "--fov-deg", "60"]) == 0
        (det,) = json.loads(out.read_text())
        assert len(det["hypotheses"]) == 3 and det["hypotheses"][0]["gamma"] == pytest.approx(det["gamma"])
        assert det["hypotheses"][0]["theta"] == pytest.approx(det["theta"])


def test_config_without_pose_head_is_a_regression():
    # A checkpoint written before the bins carries no pose_head.
    assert isinstance(pose_head({"gamma_ref": 1.0}), RegressPose)
    assert isinstance(pose_head({**TINY_BINS, "bin_sigma": 1.0}), BinnedPose)


def ambiguous_problem(n: int, rng: np.random.Generator) -> tuple[torch.Tensor, torch.Tensor]:
    """Inputs that say theta only up to a half turn, (cos 2 theta, sin 2 theta) with noise, and the
    true theta, drawn uniformly: theta and theta + 180 look the same."""
    theta = rng.uniform(0.0, 360.0, n)
    x = np.stack([np.cos(np.radians(2 * theta)), np.sin(np.radians(2 * theta))], -1) + rng.normal(0, 0.02, (n, 2))
    pose = np.stack([theta, np.full(n, 45.0), np.full(n, 1.0)], -1)
    return torch.tensor(x, dtype=torch.float32), torch.tensor(pose, dtype=torch.float32)


def trained_head(code, steps: int = 300, seed: int = 0) -> torch.nn.Module:
    torch.manual_seed(seed)
    net = torch.nn.Sequential(torch.nn.Linear(2, 64), torch.nn.ReLU(), torch.nn.Linear(64, 64), torch.nn.ReLU(),
                              torch.nn.Linear(64, code.dim))
    opt = torch.optim.Adam(net.parameters(), lr=3e-3)
    rng = np.random.default_rng(seed)
    for _ in range(steps):
        x, pose = ambiguous_problem(128, rng)
        loss = sum(v.mean() for v in code.losses(net(x), pose).values())
        opt.zero_grad()
        loss.backward()
        opt.step()
    return net


def test_on_an_ambiguous_problem_the_bins_keep_both_modes_and_the_regression_neither():
    x, pose = ambiguous_problem(200, np.random.default_rng(1))
    theta = pose[:, 0].numpy()
    bins = BinnedPose(36, 9, 1.0, 1.0)
    net = trained_head(bins)
    with torch.no_grad():
        hyps = bins.hypotheses(net(x), 2)[..., 0].numpy()  # (n, 2) thetas
    near = lambda a, b: angle_error(a, b) < 15.0  # noqa: E731
    both = (near(hyps[:, 0], theta) & near(hyps[:, 1], theta + 180)) | \
           (near(hyps[:, 1], theta) & near(hyps[:, 0], theta + 180))
    assert both.mean() > 0.9, both.mean()
    reg = RegressPose(1.0)
    net = trained_head(reg)
    with torch.no_grad():
        raw = net(x)
    # The regression answers with the mean of the two modes, (sin, cos) near the origin: no viewpoint
    # (the unit vectors of the modes have length 1), its direction mostly off both.
    assert raw[:, :2].norm(dim=-1).median() < 0.3
    guess = reg.decode(raw)[:, 0].numpy()
    to_a_mode = np.minimum(angle_error(guess, theta), angle_error(guess, theta + 180))
    assert np.mean(to_a_mode < 15.0) < 0.6, np.mean(to_a_mode < 15.0)
