"""Work on forked processes: the results of one process, in order, whatever the workers and the hand-out."""

from __future__ import annotations

import os

import numpy as np

from drwlc.core.forked import forked_map
from drwlc.evaluation.config import EvaluateConfig
from drwlc.evaluation.detect import detect_all
from drwlc.evaluation.sets import EvalSet
from drwlc.evaluation.stage import score_all
from tests.detr_toys import write_learn_checkpoint
from tests.test_evaluate import labels

TINY_MODEL = {"input_size": 32, "channels": [8, 8, 16, 16], "d_model": 16, "nhead": 2, "ffn_dim": 32,
              "num_queries": 3, "enc_layers": 1, "dec_layers": 1, "gamma_ref": 1.3}


def square_and_pid(offset, x):
    return x * x + offset, os.getpid()


def test_items_come_back_in_order_from_other_processes_costliest_handed_out_first():
    items = list(range(7))
    seen = []
    out = forked_map(square_and_pid, 10, items, workers=2, cost=[1, 5, 2, 9, 0, 3, 3], progress=seen.append)
    assert [v for v, _ in out] == [x * x + 10 for x in items]
    assert os.getpid() not in {pid for _, pid in out}
    assert len(seen) == len(items)
    serial = forked_map(square_and_pid, 10, items, workers=1)
    assert [v for v, _ in serial] == [v for v, _ in out] and {pid for _, pid in serial} == {os.getpid()}


def test_evaluate_detections_on_two_workers_are_one_workers(tmp_path):
    from drwlc.detr.inference import load_model

    models = {}
    for seed, name in enumerate(("learn", "check")):
        write_learn_checkpoint(tmp_path / f"{name}.pt", TINY_MODEL, seed=seed, confident=True)
        models[name] = load_model(tmp_path / f"{name}.pt")
    rng = np.random.default_rng(0)
    sets = [EvalSet(name, [rng.integers(0, 255, (100, 100, 3), dtype=np.uint8) for _ in range(4)], labels())
            for name in ("clean", "scenes")]
    cfg = EvaluateConfig()
    runs = [detect_all(models, sets, cfg, workers, progress=False) for workers in (1, 2)]
    assert set(runs[0]) == {(m, s) for m in models for s in ("clean", "scenes")}
    assert all(runs[0][key][0] == runs[1][key][0] and runs[0][key][0] for key in runs[0])
    scores = [score_all(models, sets, runs[0], None, 40.0, None, 20, workers, progress=False) for workers in (1, 2)]
    timing = {"images_per_s", "ms_per_image"}
    for key in runs[0]:
        assert {k: v for k, v in scores[0][key].items() if k not in timing} == \
            {k: v for k, v in scores[1][key].items() if k not in timing}
        assert "ap50_ci_low" in scores[0][key]  # the bootstrap ran in the workers
