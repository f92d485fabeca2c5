"""Work on forked processes: the results of one process, in order, whatever the workers and the hand-out."""

from __future__ import annotations

import os

import numpy as np

from drwlc.core.forked import forked_map
from drwlc.evaluation.config import EvaluateConfig
from drwlc.evaluation.parallel import detect_all
from drwlc.evaluation.sets import EvalSet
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
    cfg = EvaluateConfig(bootstrap=20)
    runs = [detect_all(models, sets, cfg, None, 40.0, None, "check", 2, 3, workers, progress=False)
            for workers in (1, 2)]
    (one, subsets, starts), (two, _, starts_two) = runs
    assert set(one) == {(m, s) for m in models for s in ("clean", "scenes")}
    timing = {"images_per_s", "ms_per_image"}
    for key in one:
        assert {k: v for k, v in one[key][0].items() if k not in timing} == \
            {k: v for k, v in two[key][0].items() if k not in timing}
        assert one[key][1] == two[key][1] and one[key][1]
    assert [len(subsets[s].images) for s in ("clean", "scenes")] == [2, 2]
    assert starts == starts_two and {r["image_id"] for r in starts["clean"]} <= {1, 2}
