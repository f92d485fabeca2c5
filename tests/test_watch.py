"""watch: strategy counts and geometry, parameter checks, and the rendered watch folder."""

from __future__ import annotations

import csv
import importlib.util
import json
import math
import sys
import types
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np
import pytest

from drwlc.core.config import from_params
from drwlc.core.errors import InputError
from drwlc.formats.transforms_json import Frame, Transforms, rig_geometry, write_transforms
from drwlc.geometry.boxes import mask_to_box
from drwlc.geometry.viewpoint import viewpoint_to_c2w
from drwlc.watch.config import WatchConfig
from drwlc.watch.folder import read_watch
from drwlc.watch.render import render_views
from drwlc.watch.strategies import (
    STRATEGIES,
    helix_viewpoints,
    loop_viewpoints,
    random_viewpoints,
    view_counts,
    watch_viewpoints,
)

ROOT = Path(__file__).resolve().parents[1]
PAPER_COUNTS = [((10, 30), 144), ((5, 30), 288), ((10, 15), 252), ((5, 15), 504), ((2, 5), 3420)]


def disc_geometry(vp, size):
    """Centre and radius (pixels) of the fake object's disc for viewpoints (N, 3)."""
    vp = np.asarray(vp, dtype=np.float64)
    r = size * (0.08 + 0.2 * vp[:, 1] / 90.0)
    cx = size / 2 + 0.1 * size * np.cos(np.radians(vp[:, 0]))
    cy = size / 2 + 0.1 * size * np.sin(np.radians(vp[:, 0]))
    return cx, cy, r


def disc_masks(vp, size):
    cx, cy, r = disc_geometry(vp, size)
    yy, xx = np.mgrid[0:size, 0:size] + 0.5
    return (xx - cx[:, None, None]) ** 2 + (yy - cy[:, None, None]) ** 2 <= r[:, None, None] ** 2


class DiscRenderer:
    """A fake NeRF: a dark disc on white whose size grows with phi and whose centre moves with theta."""

    def __init__(self, fail_after=None, nan_at=None):
        self.calls = []
        self.fail_after, self.nan_at = fail_after, nan_at

    def render_viewpoints(self, viewpoints, size, fov_deg, batch_size):
        self.calls.append(len(viewpoints))
        if self.fail_after is not None and len(self.calls) > self.fail_after:
            raise RuntimeError("renderer crashed")
        mask = disc_masks(viewpoints, size)
        rgb = np.ones((len(viewpoints), size, size, 3), np.float32)
        rgb[mask] = (0.2, 0.4, 0.6)
        alpha = mask.astype(np.float32)
        if self.nan_at is not None:
            rgb[self.nan_at, 0, 0, 0] = np.nan
        return rgb, alpha, np.zeros_like(alpha)


@pytest.mark.parametrize("strategy", STRATEGIES)
@pytest.mark.parametrize("steps,count", PAPER_COUNTS)
def test_paper_counts(strategy, steps, count):
    vp = watch_viewpoints(strategy, *steps, gamma=1.3, seed=1)
    assert vp.shape == (count, 3)
    assert np.all(vp[:, 2] == 1.3)


def test_view_counts():
    assert view_counts(10, 30) == (36, 4)
    assert view_counts(2, 5) == (180, 19)
    assert view_counts(2.5, 22.5) == (144, 5)  # non-integer steps that divide exactly


def test_loop_geometry():
    vp = loop_viewpoints(10, 15, 2.0)
    n, m = 36, 7
    grid = vp.reshape(m, n, 3)
    for j, loop in enumerate(grid):
        assert np.all(loop[:, 1] == j * 15.0)  # one elevation a loop
        np.testing.assert_allclose(loop[:, 0], np.arange(n) * 10.0)  # N evenly spaced azimuths
        np.testing.assert_allclose(np.diff(loop[:, 0]), 10.0)
    assert grid[0, 0, 1] == 0.0 and grid[-1, 0, 1] == 90.0
    assert vp[:, 0].min() >= 0 and vp[:, 0].max() < 360
    assert len({(t, p) for t, p, _ in vp}) == m * n  # no duplicates


def test_helix_geometry():
    vp = helix_viewpoints(10, 30, 1.5)
    theta, phi = vp[:, 0], vp[:, 1]
    np.testing.assert_allclose(np.remainder(np.diff(theta), 360.0), 10.0)  # + step every point
    assert theta.min() >= 0 and theta.max() < 360
    assert phi[0] == 0.0 and phi[-1] == 90.0
    d = np.diff(phi)
    assert np.all(d > 0)
    np.testing.assert_allclose(d, 90.0 / (len(vp) - 1))  # rises evenly
    # It is one route, not the loop grid in another order.
    assert not np.array_equal(np.unique(phi), np.unique(loop_viewpoints(10, 30, 1.5)[:, 1]))


def test_random_seeded_and_in_range():
    a = random_viewpoints(2, 5, 1.0, seed=7)
    b = random_viewpoints(2, 5, 1.0, seed=7)
    c = random_viewpoints(2, 5, 1.0, seed=8)
    np.testing.assert_array_equal(a, b)
    assert not np.array_equal(a, c)
    assert a[:, 0].min() >= 0 and a[:, 0].max() < 360
    assert a[:, 1].min() >= 0 and a[:, 1].max() <= 90
    # Uniform in angles: mean phi ~ 45 and both halves of each range are used.
    assert abs(a[:, 1].mean() - 45) < 2.5 and abs(a[:, 0].mean() - 180) < 10
    # Uniform on the hemisphere: sin(phi) ~ U[0, 1), so the mean elevation is lower (~32.7).
    s = random_viewpoints(2, 5, 1.0, seed=7, distribution="sphere")
    assert abs(np.sin(np.radians(s[:, 1])).mean() - 0.5) < 0.02
    assert s[:, 1].mean() < 36 and s[:, 1].max() <= 90


@pytest.mark.parametrize("kwargs,message", [
    ({"theta_step": 7}, "params.yaml: watch.theta_step=7 must divide 360"),
    ({"phi_step": 20}, "params.yaml: watch.phi_step=20 must divide 90"),
    ({"phi_step": 180}, "watch.phi_step=180 must divide 90"),
    ({"theta_step": 0}, "watch.theta_step=0 must be a positive"),
    ({"theta_step": -10}, "watch.theta_step=-10 must be a positive"),
    ({"phi_step": "ten"}, "watch.phi_step='ten' must be a positive"),
    ({"theta_step": True}, "watch.theta_step=True must be a positive"),
    ({"strategy": "spiral"}, "watch.strategy='spiral' must be one of loop, helix, random"),
])
def test_bad_watch_params(kwargs, message):
    args = {"strategy": "loop", "theta_step": 10, "phi_step": 30, **kwargs}
    with pytest.raises(InputError) as e:
        watch_viewpoints(args["strategy"], args["theta_step"], args["phi_step"], gamma=1.0)
    assert message in str(e.value)
    with pytest.raises(InputError) as e:
        from_params(WatchConfig, args, "watch")
    assert message in str(e.value) and "\n" not in str(e.value)


@pytest.mark.parametrize("section,name", [
    ({"thetastep": 10}, "watch.thetastep"),
    ({"gamma": -1.0}, "watch.gamma"),
    ({"size": 0}, "watch.size"),
    ({"fov_deg": 190}, "watch.fov_deg"),
    ({"batch_size": 0}, "watch.batch_size"),
    ({"random_distribution": "cube"}, "watch.random_distribution"),
    ({"seed": -1}, "watch.seed"),
])
def test_bad_watch_config(section, name):
    with pytest.raises(InputError, match=name.replace(".", r"\.")):
        from_params(WatchConfig, section, "watch")


def test_config_resolves_rig_geometry(tmp_path):
    frames = [Frame(f"images/{i}.png", viewpoint_to_c2w(i * 90.0, 30.0, 1.7)) for i in range(4)]
    write_transforms(tmp_path / "transforms.json", Transforms(math.radians(40), frames),
                     extra={"rig_radius": 1.6})
    radius, fov = rig_geometry(tmp_path / "transforms.json")
    assert radius == 1.6 and fov == pytest.approx(40.0)
    cfg = from_params(WatchConfig, {"strategy": "helix"}, "watch").resolve(radius, fov)
    assert cfg.gamma == 1.6 and cfg.fov_deg == pytest.approx(40.0)
    assert np.all(cfg.viewpoints()[:, 2] == 1.6)
    cfg = from_params(WatchConfig, {"gamma": 2.0, "fov_deg": 30.0}, "watch").resolve(radius, fov)
    assert cfg.gamma == 2.0 and cfg.fov_deg == 30.0
    # Without rig_radius the median camera distance stands in.
    write_transforms(tmp_path / "t2.json", Transforms(math.radians(40), frames))
    assert rig_geometry(tmp_path / "t2.json")[0] == pytest.approx(1.7)


def test_render_views_writes_watch_folder(tmp_path):
    vp = loop_viewpoints(90, 30, 1.3)  # 4 x 4 = 16 views
    renderer = DiscRenderer()
    out = render_views(renderer, vp, size=48, fov_deg=40.0, batch_size=5, out_dir=tmp_path / "watch",
                       meta={"strategy": "loop"}, progress=False)
    assert renderer.calls == [5, 5, 5, 1]  # batched
    assert sorted(p.name for p in out.iterdir()) == ["alpha", "images", "viewpoints.csv", "watch.json"]
    with open(out / "viewpoints.csv") as f:
        rows = list(csv.DictReader(f))
    assert list(rows[0]) == ["index", "file_name", "theta", "phi", "gamma"]
    assert [r["file_name"] for r in rows] == [f"images/{i:06d}.png" for i in range(16)]
    np.testing.assert_array_equal([[float(r[k]) for k in ("theta", "phi", "gamma")] for r in rows], vp)
    masks = disc_masks(vp, 48)
    for i in (0, 7, 15):
        bgr = cv2.imread(str(out / f"images/{i:06d}.png"), cv2.IMREAD_UNCHANGED)
        assert bgr.shape == (48, 48, 3) and bgr.dtype == np.uint8
        rgb = bgr[..., ::-1]
        dark = rgb[..., 0] < 128
        assert mask_to_box(dark) == mask_to_box(masks[i])  # the disc, where the viewpoint puts it
        np.testing.assert_array_equal(rgb[masks[i]][0], [51, 102, 153])  # RGB order, not BGR
        assert np.all(rgb[~masks[i]] == 255)
        alpha = cv2.imread(str(out / f"alpha/{i:06d}.png"), cv2.IMREAD_UNCHANGED)
        assert alpha.ndim == 2 and np.array_equal(alpha > 127, masks[i])
    meta = json.loads((out / "watch.json").read_text())
    assert meta == {"strategy": "loop", "count": 16, "size": 48, "fov_deg": 40.0}
    ws = read_watch(out)
    assert len(ws) == 16 and ws.meta["fov_deg"] == 40.0
    np.testing.assert_array_equal(ws.viewpoints, vp)


@dataclass
class FakeRenderResult:
    """Shaped like drwlc.nerf's RenderResult: attributes, torch tensors."""

    rgb: object
    alpha: object
    depth: object


class TorchDiscRenderer(DiscRenderer):
    def render_viewpoints(self, viewpoints, size, fov_deg, batch_size):
        import torch

        rgb, alpha, depth = super().render_viewpoints(viewpoints, size, fov_deg, batch_size)
        return FakeRenderResult(torch.from_numpy(rgb), torch.from_numpy(alpha), torch.from_numpy(depth))


def test_render_views_accepts_tensors_and_mappings(tmp_path):
    vp = helix_viewpoints(90, 45, 1.0)
    ref = render_views(DiscRenderer(), vp, 20, 40.0, 4, tmp_path / "a", progress=False)
    out = render_views(TorchDiscRenderer(), vp, 20, 40.0, 4, tmp_path / "b", progress=False)

    class MappingRenderer(DiscRenderer):
        def render_viewpoints(self, *a, **k):
            rgb, alpha, _ = super().render_viewpoints(*a, **k)
            return {"rgb": rgb, "alpha": alpha[..., None]}

    out2 = render_views(MappingRenderer(), vp, 20, 40.0, 4, tmp_path / "c", progress=False)
    for i in range(len(vp)):
        for sub in ("images", "alpha"):
            name = f"{sub}/{i:06d}.png"
            assert (out / name).read_bytes() == (ref / name).read_bytes() == (out2 / name).read_bytes()


def test_render_views_failure_keeps_previous_folder(tmp_path):
    out = tmp_path / "watch"
    render_views(DiscRenderer(), loop_viewpoints(180, 90, 1.0), 16, 40.0, 8, out, progress=False)
    before = sorted(str(p.relative_to(out)) for p in out.rglob("*"))
    with pytest.raises(RuntimeError):
        render_views(DiscRenderer(fail_after=1), loop_viewpoints(90, 30, 1.0), 16, 40.0, 4, out, progress=False)
    assert sorted(str(p.relative_to(out)) for p in out.rglob("*")) == before
    assert [p.name for p in tmp_path.iterdir()] == ["watch"]  # no temporary folder left behind
    with pytest.raises(InputError, match="non-finite values at viewpoint 2"):
        render_views(DiscRenderer(nan_at=2), loop_viewpoints(90, 30, 1.0), 16, 40.0, 8, out, progress=False)
    assert sorted(str(p.relative_to(out)) for p in out.rglob("*")) == before


def test_two_workers_write_the_same_folder_and_a_workers_failure_keeps_the_previous_one(tmp_path):
    vp = loop_viewpoints(30, 30, 1.0)  # 48 views: 12 batches of 4, shared by two forked processes
    one = render_views(DiscRenderer(), vp, 20, 40.0, 4, tmp_path / "one", progress=False)
    two = render_views(DiscRenderer(), vp, 20, 40.0, 4, tmp_path / "two", progress=False, workers=2)
    files = sorted(p.relative_to(one) for p in one.rglob("*") if p.is_file())
    assert len(files) == 2 * 48 + 2 and files == sorted(p.relative_to(two) for p in two.rglob("*") if p.is_file())
    assert all((one / f).read_bytes() == (two / f).read_bytes() for f in files)
    with pytest.raises(InputError, match="non-finite values at viewpoint 2"):  # raised in a worker
        render_views(DiscRenderer(nan_at=2), vp, 20, 40.0, 4, two, progress=False, workers=2)
    assert all((one / f).read_bytes() == (two / f).read_bytes() for f in files)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["one", "two"]


def test_read_watch_errors(tmp_path):
    with pytest.raises(InputError, match="viewpoints.csv: watch viewpoints file not found"):
        read_watch(tmp_path)
    (tmp_path / "viewpoints.csv").write_text("index,file_name,theta,phi,gamma\n")
    with pytest.raises(InputError, match="the watch set is empty"):
        read_watch(tmp_path)
    (tmp_path / "viewpoints.csv").write_text("index,file_name,theta,phi,gamma\n0,images/0.png,10,95,1\n")
    with pytest.raises(InputError, match="line 2 viewpoint"):
        read_watch(tmp_path)
    (tmp_path / "viewpoints.csv").write_text("index,file_name,theta\n")
    with pytest.raises(InputError, match="header must have columns"):
        read_watch(tmp_path)


def _load_stage(name):
    spec = importlib.util.spec_from_file_location(f"stage_{name}", ROOT / "stages" / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_watch_stage(tmp_path, monkeypatch):
    loaded = []
    fake = types.ModuleType("drwlc.nerf")
    fake.load_renderer = lambda path: loaded.append(str(path)) or DiscRenderer()
    fake.read_meta = lambda path: {"nerf_id": "abc"}
    monkeypatch.setitem(sys.modules, "drwlc.nerf", fake)
    frames = [Frame(f"images/{i}.png", viewpoint_to_c2w(i * 90.0, 0.0, 1.3)) for i in range(4)]
    write_transforms(tmp_path / "rig/transforms.json", Transforms(math.radians(35), frames),
                     extra={"rig_radius": 1.3})
    (tmp_path / "params.yaml").write_text(
        "watch:\n  strategy: helix\n  theta_step: 90\n  phi_step: 45\n  gamma: null\n  size: 24\n"
        "  fov_deg: null\n  batch_size: 4\n")
    stage = _load_stage("watch")
    args = ["--params", str(tmp_path / "params.yaml"), "--nerf", str(tmp_path / "nerf"),
            "--rig", str(tmp_path / "rig"), "--out", str(tmp_path / "watch"), "--no-progress"]
    stage.main(args)
    assert loaded == [str(tmp_path / "nerf")]
    ws = read_watch(tmp_path / "watch")
    assert len(ws) == 12 and np.all(ws.viewpoints[:, 2] == 1.3)
    assert ws.meta["strategy"] == "helix" and ws.meta["fov_deg"] == pytest.approx(35.0) and ws.meta["nerf_id"] == "abc"
    (tmp_path / "params.yaml").write_text("watch:\n  theta_step: 7\n")
    with pytest.raises(SystemExit) as e:
        stage.run_stage(stage.main, args)
    assert e.value.code == 2
