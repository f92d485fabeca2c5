"""Refinement of many images on several processes.

Images are independent and the refiner draws nothing at random, so each worker refines its
share with the same `Refiner` and the results, gathered in order, are the ones one process
gives. The workers are forked: they inherit the refiner (its NerfTree tensors and compiled
ray marcher) as it is; spawned workers unpickle and recompile it, and their poses differed from
one process's in the 8th digit. A forked child must not touch a thread pool its parent has
run (cv2.setNumThreads in a forked worker never returned in the test suite), so OpenCV and
torch are put on one thread in the parent before the fork, and back after.

numpy's BLAS (OpenBLAS) runs on one thread throughout: the template match's products are
small, and two forked workers each waking two BLAS threads on two cores spent half their time
waiting (scenes, 60 images on 2 workers: 356 ms a detection, 173 on one BLAS thread).
"""

from __future__ import annotations

import multiprocessing
import time
from contextlib import contextmanager

from threadpoolctl import threadpool_limits

_refiner = None  # the forked workers' refiner, set before the fork


def _refine_timed(refiner, item) -> tuple[list[dict], float]:
    image, detections, intr = item
    started = time.perf_counter()
    results = refiner.refine_image_results(image, detections, intr)
    return results, time.perf_counter() - started


def _refine_in_worker(item) -> tuple[list[dict], float]:
    return _refine_timed(_refiner, item)


@contextmanager
def _one_thread():
    """OpenCV and torch on one thread (no pool to inherit half-alive), restored on exit."""
    import cv2
    import torch

    cv_threads, torch_threads = cv2.getNumThreads(), torch.get_num_threads()
    cv2.setNumThreads(1)
    torch.set_num_threads(1)
    try:
        yield
    finally:
        cv2.setNumThreads(cv_threads)
        torch.set_num_threads(torch_threads)


def refine_images(refiner, items: list, workers: int = 1) -> list[tuple[list[dict], float]]:
    """[(uint8 image (H, W, 3), its detections best first, `Intrinsics`)] -> [(refined results
    (`Refiner.refine_image_results`), seconds)], in the items' order, on `workers` processes
    (1, or no fork on this platform: this one)."""
    global _refiner
    with threadpool_limits(limits=1, user_api="blas"):  # forked workers inherit it
        if workers <= 1 or len(items) < 2 or "fork" not in multiprocessing.get_all_start_methods():
            return [_refine_timed(refiner, item) for item in items]
        _refiner = refiner
        try:
            with _one_thread(), multiprocessing.get_context("fork").Pool(min(workers, len(items))) as pool:
                return pool.map(_refine_in_worker, items, chunksize=1)
        finally:
            _refiner = None
