"""Random streams: distinct purposes get distinct streams from one seed.

The held-out and test sets can never share draws with anything used for training: each set and
each training input draws from `rng_for(seed, STREAM_...)`, its own stream of the seed.
"""

from __future__ import annotations

import numpy as np

(STREAM_CAPTURE, STREAM_HELDOUT, STREAM_BACKGROUNDS, STREAM_TEST_CLEAN, STREAM_TEST_SCENES,
 STREAM_TEST_SHADOWS, STREAM_TEST_PHOTOS, STREAM_TEST_ROOMS_HELDOUT, STREAM_TEST_CAPTURE,
 STREAM_TEST_PHOTOS_SCALES) = range(10)


def rng_for(seed: int, stream: int) -> np.random.Generator:
    return np.random.default_rng(np.random.SeedSequence([int(seed), int(stream)]))
