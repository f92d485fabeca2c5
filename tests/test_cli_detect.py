"""`drwlc detect` on a folder: COCO results in original pixels, overlays, one corrupt file skipped."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest

from detr_toys import write_learn_checkpoint
from drwlc import cli
from drwlc.io import write_png

TINY_MODEL = {"input_size": 32, "channels": [8, 8, 16, 16], "d_model": 16, "nhead": 2, "ffn_dim": 32,
              "num_queries": 3, "enc_layers": 1, "dec_layers": 1}


@pytest.fixture(scope="module")
def model_path(tmp_path_factory):
    path = tmp_path_factory.mktemp("model") / "model.pt"
    write_learn_checkpoint(path, TINY_MODEL, step=1, categories=[{"id": 7, "name": "racecar"}])
    return path


@pytest.fixture()
def folder(tmp_path):
    d = tmp_path / "images"
    rng = np.random.default_rng(0)
    write_png(d / "a_wide.png", rng.integers(0, 255, (40, 90, 3), dtype=np.uint8))
    write_png(d / "b_tall.png", rng.integers(0, 255, (70, 30, 3), dtype=np.uint8))
    (d / "c_corrupt.png").write_bytes(b"\x89PNG not really")
    return d


def test_folder_with_a_corrupt_file(model_path, folder, tmp_path, capsys):
    out = tmp_path / "pred.json"
    status = cli.main(["detect", str(folder), "--model", str(model_path), "--out", str(out),
                       "--score-threshold", "0", "--top-k", "2", "--overlay", str(tmp_path / "overlay")])
    assert status == 1
    err = capsys.readouterr().err
    assert "c_corrupt.png" in err and err.count("error:") == 1
    results = json.loads(out.read_text())
    files = {r["file_name"].rsplit("/", 1)[-1] for r in results}
    assert files == {"a_wide.png", "b_tall.png"}
    sizes = {"a_wide.png": (90, 40), "b_tall.png": (30, 70)}
    for r in results:
        w, h = sizes[r["file_name"].rsplit("/", 1)[-1]]
        x, y, bw, bh = r["bbox"]
        assert 0 <= x and x + bw <= w + 1e-6 and 0 <= y and y + bh <= h + 1e-6
        assert r["category_id"] == 7 and 0 <= r["theta"] < 360 and 0 <= r["phi"] <= 90 and r["gamma"] > 0
    assert sorted(p.name for p in (tmp_path / "overlay").iterdir()) == ["a_wide.png", "b_tall.png"]


def test_field_of_view_rescales_gamma(model_path):
    class M:
        fov_deg = 40.0
    assert cli.gamma_scale(M(), 40.0, 128, 128) == pytest.approx(1.0)
    # A narrower lens (longer focal) sees the object larger at the same distance: gamma grows.
    assert cli.gamma_scale(M(), 20.0, 128, 128) > 2.0
    assert cli.gamma_scale(M(), None, 128, 128) == 1.0


def test_bad_input_is_one_line(model_path, tmp_path):
    proc = subprocess.run([sys.executable, "-m", "drwlc", "detect", str(tmp_path / "missing"),
                           "--model", str(model_path), "--out", str(tmp_path / "p.json")],
                          capture_output=True, text=True)
    assert proc.returncode == 2
    assert proc.stderr.strip().count("\n") == 0 and "no such file or folder" in proc.stderr
    assert not (tmp_path / "p.json").exists()
