"""Independent work items on several forked processes, the results in the items' order.

The workers are forked: they inherit the parent's state (models, NerfTree tensors, the compiled
ray marcher, images in memory) as it is; spawned workers would unpickle and recompile it, and
refined poses differed from one process's in the 8th digit. A forked child must not touch a thread
pool its parent has run (cv2.setNumThreads in a forked worker never returned in the test suite), so
OpenCV and torch are put on one thread in the parent before the fork, and back after.

numpy's BLAS (OpenBLAS) runs on one thread throughout: the work items' products are small, and two
forked workers each waking two BLAS threads on two cores spent half their time waiting (scenes, 60
images refined on 2 workers: 356 ms a detection, 173 on one BLAS thread).
"""

from __future__ import annotations

import multiprocessing
import sys
from contextlib import contextmanager
from typing import Callable, Sequence

from threadpoolctl import threadpool_limits

_state = None  # what the forked workers inherit, set before the fork


def _call(task):
    function, item = task
    return function(_state, item)


@contextmanager
def _one_thread():
    """OpenCV and torch on one thread (no pool to inherit half-alive), restored on exit; a library
    this process has not imported has no pool, and is not imported for it (torch takes 3 s)."""
    cv2, torch = sys.modules.get("cv2"), sys.modules.get("torch")
    pools = []
    if cv2 is not None:
        pools.append((cv2.getNumThreads, cv2.setNumThreads))
    if torch is not None:
        pools.append((torch.get_num_threads, torch.set_num_threads))
    before = [get() for get, _ in pools]
    for _, set_threads in pools:
        set_threads(1)
    try:
        yield
    finally:
        for (_, set_threads), threads in zip(pools, before):
            set_threads(threads)


def forked_map(function: Callable, state, items: Sequence, workers: int = 1, cost: Sequence[float] | None = None,
               progress: Callable | None = None) -> list:
    """[function(state, item) for item in items] on `workers` forked processes (1, or no fork on this
    platform: this one). `function` is a module-level function (sent by name); `state` is inherited,
    never pickled. With `cost` the items are handed out costliest first (the last one to start is a
    short one), the results still in the items' order; `progress(n)` is called as results arrive."""
    global _state
    order = sorted(range(len(items)), key=lambda i: -cost[i]) if cost is not None else list(range(len(items)))
    out = [None] * len(items)
    with threadpool_limits(limits=1, user_api="blas"):  # forked workers inherit it
        if workers <= 1 or len(items) < 2 or "fork" not in multiprocessing.get_all_start_methods():
            for i in order:
                out[i] = function(state, items[i])
                progress and progress(1)
            return out
        _state = state
        try:
            with _one_thread(), multiprocessing.get_context("fork").Pool(min(workers, len(items))) as pool:
                for i, result in zip(order, pool.imap(_call, [(function, items[i]) for i in order], chunksize=1)):
                    out[i] = result
                    progress and progress(1)
        finally:
            _state = None
    return out
