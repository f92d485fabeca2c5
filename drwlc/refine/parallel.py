"""Refinement of many images on several processes.

Images are independent and the refiner draws nothing at random, so each worker refines its
share with the same `Refiner` and the results, gathered in order, are the ones one process
gives (the forked workers and their threads: `drwlc.core.forked`).
"""

from __future__ import annotations

import time

from drwlc.core.forked import forked_map


def refine_timed(refiner, item) -> tuple[list[dict], float]:
    """(image, its detections best first, `Intrinsics`) -> (refined results, seconds)."""
    image, detections, intr = item
    started = time.perf_counter()
    results = refiner.refine_image_results(image, detections, intr)
    return results, time.perf_counter() - started


def refine_images(refiner, items: list, workers: int = 1, progress=None) -> list[tuple[list[dict], float]]:
    """[(uint8 image (H, W, 3), its detections best first, `Intrinsics`)] -> [(refined results
    (`Refiner.refine_image_results`), seconds)], in the items' order, on `workers` processes."""
    return forked_map(refine_timed, refiner, items, workers, progress=progress)
