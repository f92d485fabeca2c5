"""The test sets with exact ground truth: clean, rooms (scenes, shadows, rooms_heldout), photos,
and a real capture's held-out frames; the testsets stage."""
