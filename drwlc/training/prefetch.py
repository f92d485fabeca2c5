"""The next step's batch built on a second thread while the model trains on this one.

DVC runs one stage at a time, and learn and check train on one torch thread (two measured
slower on these two cores: docs/experiments.md), so the second core idles while a step's
batch is decoded, augmented, composited or rendered (a quarter of learn's step, more of
check's). `prefetch` wraps the batch iterator of a training loop: while step k trains, a
worker thread draws step k + 1's batch, unless `ahead(k + 1)` says that batch depends on the
weights step k is still changing (check's Rect predictions when it refreshes its pool); that
one is drawn in the loop's own thread when asked for, after step k.

The batches are the same either way: every batch is a function of its step's seed alone
(never torch's global generator, which the loop reseeds for dropout), the iterator is only
ever advanced by one thread at a time, and the worker runs torch on the loop's thread count.
"""

from __future__ import annotations

from concurrent.futures import ThreadPoolExecutor
from typing import Callable, Iterable, Iterator

import torch

_END = object()


def _advance(it: Iterator):
    try:
        return next(it)
    except StopIteration:
        return _END


def prefetch(batches: Iterable, start: int = 0, ahead: Callable[[int], bool] = lambda step: True,
             enabled: bool = True) -> Iterator:
    """The items of `batches` (step `start`'s first), each drawn while the one before it is in use
    when `ahead(its step)` allows (`enabled` False: `batches` as it is)."""
    it = iter(batches)
    if not enabled:
        yield from it
        return
    threads = torch.get_num_threads()
    with ThreadPoolExecutor(1, thread_name_prefix="prefetch", initializer=torch.set_num_threads,
                            initargs=(threads,)) as worker:
        step, pending = start, None
        while True:
            item = pending.result() if pending is not None else _advance(it)
            if item is _END:
                return
            pending = worker.submit(_advance, it) if ahead(step + 1) else None
            yield item
            step += 1
