"""Refinement of many images on several processes.

Images are independent and the refiner draws nothing at random, so each worker refines its
share with the same `Refiner` and the results, gathered in order, are the ones one process
gives. The workers are forked: they inherit the refiner (its NerfTree tensors and compiled
ray marcher) instead of receiving a pickled copy, and refine on one thread each.
"""

from __future__ import annotations

import multiprocessing
import time

_refiner = None  # the forked workers' refiner, set by `_start_worker`


def _start_worker(refiner) -> None:
    global _refiner
    import cv2
    import torch

    _refiner = refiner
    torch.set_num_threads(1)
    cv2.setNumThreads(1)


def _refine_timed(refiner, item) -> tuple[list[dict], float]:
    image, detections, intr = item
    started = time.perf_counter()
    results = refiner.refine_image_results(image, detections, intr)
    return results, time.perf_counter() - started


def _refine_in_worker(item) -> tuple[list[dict], float]:
    return _refine_timed(_refiner, item)


def refine_images(refiner, items: list, workers: int = 1) -> list[tuple[list[dict], float]]:
    """[(uint8 image (H, W, 3), its detections best first, `Intrinsics`)] -> [(refined results
    (`Refiner.refine_image_results`), seconds)], in the items' order, on `workers` processes
    (1: this one)."""
    if workers <= 1 or len(items) < 2 or "fork" not in multiprocessing.get_all_start_methods():
        return [_refine_timed(refiner, item) for item in items]
    context = multiprocessing.get_context("fork")
    with context.Pool(min(workers, len(items)), initializer=_start_worker, initargs=(refiner,)) as pool:
        return pool.map(_refine_in_worker, items, chunksize=1)
