"""nerf_fit on a toy capture: the stage's outputs, tree against network, resume, bad input."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import torch
import yaml
from nerf_toys import TOY_FIT, toy_viewpoints, write_capture

from drwlc.core.config import from_params
from drwlc.core.errors import InputError
from drwlc.geometry.viewpoint import look_at_c2w, viewpoint_to_c2w
from drwlc.nerf import load_renderer, read_meta
from drwlc.nerf import train as train_mod
from drwlc.nerf.config import NerfFitConfig
from drwlc.nerf.data import load_capture
from drwlc.nerf.pipeline import run_nerf_fit
from drwlc.pipeline.params_yaml import leaves

ROOT = Path(__file__).resolve().parents[1]


def fit_config(**changes) -> NerfFitConfig:
    """The toy fit's parameters, changed by `changes`, checked as the stage checks them."""
    return from_params(NerfFitConfig, {**TOY_FIT, **changes}, "nerf_fit")


@pytest.fixture(scope="module")
def toy(tmp_path_factory):
    """A toy rig and held-out set, fitted once by the stage pipeline."""
    d = tmp_path_factory.mktemp("nerf_toy")
    write_capture(d / "rig")
    vp = toy_viewpoints()[:6].copy()
    vp[:, 0] += 20.0
    vp[:, 1] = np.clip(vp[:, 1] + 10.0, 0.0, 80.0)
    write_capture(d / "heldout", viewpoints=vp, masks=True)
    metrics = run_nerf_fit(fit_config(), d / "rig", d / "heldout", d / "nerf", d / "reports", d / "cache",
                           progress=False)
    return d, metrics, vp


def test_stage_writes_tree_network_meta_and_report(toy):
    d, m, _ = toy
    assert {p.name for p in (d / "nerf").iterdir()} == {"tree.pt", "network.pt", "meta.json"}
    meta = read_meta(d / "nerf")
    assert abs(meta["fov_deg"] - 40.0) < 1e-6 and abs(meta["rig_radius"] - 1.3) < 1e-3
    on_disk = json.loads((d / "reports" / "metrics.json").read_text())
    assert on_disk == m
    for k in ("psnr", "ssim", "mask_iou"):
        assert np.isfinite(m["network"][k]) and np.isfinite(m["tree"][k])
    assert m["heldout_views"] == 6 and m["tree_ms_per_view_128"] > 0 and m["fit_seconds"] > 0
    assert m["tree"]["mask_iou"] > 0.7          # it learned the sphere's silhouette
    assert (d / "reports" / "heldout.png").stat().st_size > 0
    assert (d / "reports" / "live" / "plots" / "metrics" / "train" / "loss.tsv").is_file()
    assert not (d / "cache").exists()            # the checkpoint goes once the stage succeeds


def test_tree_render_matches_network_render(toy):
    d, _, vp = toy
    tree, net = load_renderer(d / "nerf"), load_renderer(d / "nerf", network=True)
    assert tree.parameters() == [] and all(not p.requires_grad for p in net.parameters())
    a, b = tree.render_viewpoints(vp, 32, 40.0, 4), net.render_viewpoints(vp, 32, 40.0, 4)
    assert a.rgb.shape == (6, 32, 32, 3)
    mse = float(((a.rgb - b.rgb) ** 2).mean())
    assert -10 * np.log10(mse) > 30.0
    assert float(((a.alpha > 0.5) ^ (b.alpha > 0.5)).float().mean()) < 0.01


def test_fitted_sphere_normals_point_outward_and_relit_figure(toy):
    from test_nerf_relight import normal_errors

    d, m, vp = toy
    err = normal_errors(load_renderer(d / "nerf"), vp, 32, min_length=0.8)  # a soft fitted surface
    # The toy fit (120 steps) leaves its surface bumpy, so a looser bound than the baked analytic
    # sphere's (test_nerf_relight): measured mean 10.2, median 7.9, 95th percentile 22.6 degrees.
    print(f"fitted sphere normals: mean {float(err.mean()):.2f}, median {float(err.median()):.2f}, "
          f"95% {float(err.quantile(0.95)):.2f} deg")
    assert float(err.median()) < 10.0 and float(err.mean()) < 14.0
    # The toy capture records no light: the uniform assumption, so the rig-light relit view is the render.
    assert (d / "reports" / "relit.png").stat().st_size > 0 and m["relit_rig_vs_baked_psnr"] > 60.0


def test_a_capture_without_heldout_frames_skips_the_metrics_but_writes_every_declared_output(toy, tmp_path):
    d, _, _ = toy
    (tmp_path / "heldout").mkdir()
    (tmp_path / "heldout" / "NO_GROUND_TRUTH").write_text("real capture\n")
    m = run_nerf_fit(fit_config(steps=10), d / "rig", tmp_path / "heldout", tmp_path / "nerf", tmp_path / "reports",
                     tmp_path / "cache", progress=False)
    assert "tree" not in m and "no held-out frames" in m["note"]
    assert (tmp_path / "nerf" / "tree.pt").is_file() and (tmp_path / "reports" / "heldout.png").stat().st_size > 0
    per_view = json.loads((tmp_path / "reports" / "heldout_per_view.json").read_text())
    assert per_view["tree"] == [] and "no held-out frames" in per_view["note"]


def test_checkpoint_resume_continues_exactly(toy, tmp_path, monkeypatch):
    d, _, _ = toy
    cap = load_capture(d / "rig")
    cfg = fit_config(steps=30, checkpoint_every=10)
    reference = train_mod.fit(cap, cfg, progress=False)

    from drwlc.training import trainer  # the one loop writes every checkpoint

    real_save = trainer.save_checkpoint
    saves = []

    class Interrupted(Exception):
        pass

    def save_then_die(*args, **kw):
        real_save(*args, **kw)
        saves.append(args[1]["step"])
        if len(saves) == 2:
            raise Interrupted

    monkeypatch.setattr(trainer, "save_checkpoint", save_then_die)
    with pytest.raises(Interrupted):
        train_mod.fit(cap, cfg, resume_dir=tmp_path, progress=False)
    monkeypatch.setattr(trainer, "save_checkpoint", real_save)
    resumed = train_mod.fit(cap, cfg, resume_dir=tmp_path, progress=False)
    assert saves == [10, 20] and resumed.resumed_from == 20
    assert resumed.history == reference.history  # the curve (and meta.json's train_psnr) too
    for (k, a), b in zip(reference.field.state_dict().items(), resumed.field.state_dict().values()):
        assert torch.equal(a, b), k  # bit for bit
    assert torch.equal(reference.occupancy.density, resumed.occupancy.density)
    # A checkpoint of other knobs is not resumed.
    other = train_mod.fit(cap, fit_config(steps=30, checkpoint_every=10, seed=1), resume_dir=tmp_path,
                          progress=False)
    assert other.resumed_from == 0


def test_two_runs_write_the_same_artifact_and_the_same_curve(toy, tmp_path):
    """No timing or other run-to-run noise in data/nerf: DVC sees the same outputs."""
    d, first, _ = toy
    again = run_nerf_fit(fit_config(), d / "rig", d / "heldout", tmp_path / "nerf", tmp_path / "reports",
                         tmp_path / "cache", progress=False)
    for name in ("tree.pt", "network.pt", "meta.json"):
        assert (tmp_path / "nerf" / name).read_bytes() == (d / "nerf" / name).read_bytes(), name
    assert "seconds" not in (d / "nerf" / "meta.json").read_text()
    curve = Path("live") / "plots" / "metrics" / "train" / "loss.tsv"
    assert (tmp_path / "reports" / curve).read_bytes() == (d / "reports" / curve).read_bytes()
    timings = ("fit_seconds", "bake_seconds", "stage_seconds", "network_ms_per_view", "tree_ms_per_view_128")
    assert {k: v for k, v in again.items() if k not in timings} == {k: v for k, v in first.items() if k not in timings}


def _scaled_copy(src: Path, dst: Path, scale: float) -> Path:
    """`src` capture with the scene `scale` times the size: the same images (a uniform scale of
    scene and cameras leaves every pixel as it is), camera positions and rig radius x scale."""
    shutil.copytree(src, dst)
    doc = json.loads((dst / "transforms.json").read_text())
    for fr in doc["frames"]:
        m = np.asarray(fr["transform_matrix"])
        m[:3, 3] *= scale
        fr["transform_matrix"] = m.tolist()
    doc["rig_radius"] = 1.3 * scale
    (dst / "transforms.json").write_text(json.dumps(doc))
    return dst


@pytest.mark.parametrize("scale", [0.1, 4.0])
def test_a_scaled_scene_fits_as_the_reference_one(toy, tmp_path, scale):
    # The scene-unit knobs (near, aabb_margin) and the initial density are for the reference rig;
    # an object of another size used to collapse to an empty scene (occupancy 0) when it was small.
    d, m, _ = toy
    rig, held = _scaled_copy(d / "rig", tmp_path / "rig", scale), _scaled_copy(d / "heldout", tmp_path / "held", scale)
    cfg = fit_config()
    scaled = run_nerf_fit(cfg, rig, held, tmp_path / "nerf", tmp_path / "reports", tmp_path / "cache", progress=False)
    assert abs(read_meta(tmp_path / "nerf")["rig_radius"] - 1.3 * scale) < 1e-6
    assert scaled["tree"]["mask_iou"] > 0.7
    assert abs(scaled["tree"]["psnr"] - m["tree"]["psnr"]) < 1.5


def test_too_few_frames(tmp_path):
    write_capture(tmp_path, viewpoints=toy_viewpoints()[:5], size=16)
    with pytest.raises(InputError, match="5 frames.*at least 8"):
        load_capture(tmp_path)


def test_poses_without_a_common_centre(tmp_path):
    vp = toy_viewpoints()[:10]
    eye = viewpoint_to_c2w(*vp[3])[:3, 3]
    away = look_at_c2w(eye, eye + np.array([0.3, 0.9, 0.0]))  # frame 3 looks away from the object
    write_capture(tmp_path, viewpoints=vp, size=16, c2w_override={3: away})
    with pytest.raises(InputError, match=r"common centre: frames\[3\]"):
        load_capture(tmp_path)


def test_mixed_image_sizes(tmp_path):
    vp = toy_viewpoints()[:9]
    write_capture(tmp_path, viewpoints=vp, sizes=[16] * 8 + [20])
    with pytest.raises(InputError, match="008.png.*mixed sizes"):
        load_capture(tmp_path)


def test_non_finite_loss_is_an_input_error(toy):
    d, _, _ = toy
    cap = load_capture(d / "rig")
    cap.images[0, 0, 0, 0] = float("nan")
    cfg = fit_config(steps=5, batch_rays=100000)
    with pytest.raises(InputError, match="nerf_fit: loss is not finite at step 1"):
        train_mod.fit(cap, cfg, progress=False)


def test_bad_params():
    with pytest.raises(InputError, match="nerf_fit.steps"):
        fit_config(steps=-1)
    with pytest.raises(InputError, match="nerf_fit.grid_levelz is not a known parameter"):
        fit_config(grid_levelz=[8])


def test_stage_script_bad_capture_exits_2_and_writes_nothing(tmp_path):
    write_capture(tmp_path / "rig", viewpoints=toy_viewpoints()[:4], size=16)
    settings = set(leaves(NerfFitConfig))  # a params file holds no fixed value
    (tmp_path / "params.yaml").write_text(yaml.safe_dump({"nerf_fit": {k: v for k, v in TOY_FIT.items()
                                                                       if k in settings}}))
    r = subprocess.run([sys.executable, str(ROOT / "stages" / "nerf_fit.py"), "--params", str(tmp_path / "params.yaml"),
                        "--rig", str(tmp_path / "rig"), "--heldout", str(tmp_path / "none"),
                        "--out", str(tmp_path / "nerf"), "--reports", str(tmp_path / "reports"),
                        "--resume-dir", str(tmp_path / "c"), "--no-progress"],
                       capture_output=True, text=True, cwd=tmp_path, timeout=120)
    assert r.returncode == 2
    assert len(r.stderr.strip().splitlines()) == 1 and "4 frames" in r.stderr
    assert not (tmp_path / "nerf").exists() and not (tmp_path / "reports").exists()
