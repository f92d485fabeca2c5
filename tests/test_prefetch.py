"""drwlc.training.prefetch: the same items in the same order, drawn a step ahead on another
thread except where `ahead` says the item needs the step before it; learn and check train
to the same bits with it and without."""

from __future__ import annotations

import threading

import pytest
import torch

from drwlc.training.prefetch import prefetch


def same_states(a, b) -> None:
    """The two checkpoints hold the same weights and optimiser state, bit for bit (their configs
    differ by the prefetch flag)."""
    from drwlc.detr.checkpoint import read_model_checkpoint

    a, b = read_model_checkpoint(a), read_model_checkpoint(b)
    assert a["model"].keys() == b["model"].keys()
    assert all(torch.equal(a["model"][k], b["model"][k]) for k in a["model"])
    for x, y in zip(a["optimizer"]["state"].values(), b["optimizer"]["state"].values()):
        assert all(torch.equal(x[k], y[k]) for k in x)


def counted(n: int, log: list):
    for i in range(n):
        log.append((i, threading.current_thread().name))
        yield i


def test_items_come_in_order_and_are_drawn_a_step_ahead_on_the_worker():
    log: list = []
    assert list(prefetch(counted(5, log))) == [0, 1, 2, 3, 4]
    where = dict(log)
    assert where[0] == threading.current_thread().name                     # the first: nothing to overlap
    assert all(where[i].startswith("prefetch") for i in range(1, 5))
    assert list(prefetch(counted(3, []), enabled=False)) == [0, 1, 2]


def test_an_item_that_must_wait_is_drawn_after_the_step_before_it():
    state = {"trained": -1}

    def batches():
        for step in range(6):
            yield step, state["trained"]  # what the "weights" were when the batch was drawn

    seen = []
    for step, trained_when_drawn in prefetch(batches(), ahead=lambda s: s % 3 != 0):
        seen.append((step, trained_when_drawn))
        state["trained"] = step  # the loop's step changes the weights
    # Steps 0 and 3 (ahead False) saw every step before them; the others may have been drawn early.
    assert [s for s, _ in seen] == list(range(6))
    assert dict(seen)[3] == 2 and dict(seen)[0] == -1


def test_an_error_drawing_a_batch_reaches_the_loop():
    def failing():
        yield 0
        raise ValueError("no render shows the object")

    it = prefetch(failing())
    assert next(it) == 0
    with pytest.raises(ValueError, match="no render"):
        next(it)


def test_the_worker_runs_torch_on_the_loops_threads():
    threads = torch.get_num_threads()

    def seen():
        while True:
            yield torch.get_num_threads()

    try:
        torch.set_num_threads(1)
        it = prefetch(seen())
        assert [next(it) for _ in range(3)] == [1, 1, 1]
    finally:
        torch.set_num_threads(threads)


def test_learn_with_and_without_prefetch_trains_the_same_weights(tmp_path, monkeypatch):
    from drwlc.detr.synthetic import write_synthetic_renders
    from drwlc.detr.train import train
    from tests.test_detr_train import TINY

    labels = write_synthetic_renders(tmp_path / "renders", 10, size=48, seed=0)
    monkeypatch.setenv("DRWLC_PREFETCH", "on")  # a machine setting (drwlc.core.machine)
    on = train(TINY, labels, tmp_path / "renders", tmp_path / "a.pt", progress=False)
    monkeypatch.setenv("DRWLC_PREFETCH", "off")
    off = train(TINY, labels, tmp_path / "renders", tmp_path / "b.pt", progress=False)
    assert on["step"] == off["step"] == TINY["steps"]
    assert on["weights_sha256"] == off["weights_sha256"] and on["loss"] == off["loss"]
    same_states(tmp_path / "a.pt", tmp_path / "b.pt")


def test_check_with_and_without_prefetch_trains_the_same_weights(tmp_path, monkeypatch):
    from drwlc.check.train import train_check
    from tests.detr_toys import write_learn_checkpoint
    from tests.test_check_train import FOV, RADIUS, SIZE, TINY_MODEL, backgrounds, small_config, toy_tree_renderer

    learn = tmp_path / "learn.pt"
    write_learn_checkpoint(learn, TINY_MODEL)
    renderer = toy_tree_renderer()
    # 6 steps over 3 refreshes: steps drawn ahead and steps drawn after their predecessor.
    runs = {}
    for flag in (True, False):
        monkeypatch.setenv("DRWLC_PREFETCH", "on" if flag else "off")
        runs[flag] = train_check(small_config(steps=6, R=32), learn, renderer, backgrounds(), tmp_path / f"{flag}.pt",
                                 SIZE, FOV, RADIUS, progress=False)
    assert runs[True]["weights_sha256"] == runs[False]["weights_sha256"]
    assert runs[True]["loss"] == runs[False]["loss"] and runs[True]["rendered_views"] == 32
    same_states(tmp_path / "True.pt", tmp_path / "False.pt")
