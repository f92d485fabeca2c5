"""numba's on-disk cache, outside the source tree (nothing here compiles).

DVC hashes drwlc/ as a stage dependency: numba's default cache (__pycache__ beside the source)
must never be used, so both the marcher and its kernels point numba here before any kernel is
decorated.
"""

from __future__ import annotations

import os


# ---- availability -----------------------------------------------------------------------
def _cache_dir() -> str:
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return os.path.join(base, "drwlc", "numba")


def use_cache_dir() -> None:
    """Point numba's on-disk cache outside the source tree (NUMBA_CACHE_DIR, default
    ~/.cache/drwlc/numba) before any kernel is decorated. DVC hashes drwlc/ as a stage
    dependency: numba's default cache (__pycache__ beside the source) must never be used."""
    os.environ.setdefault("NUMBA_CACHE_DIR", _cache_dir())
    import numba

    if not numba.config.CACHE_DIR:  # numba was imported before the variable was set
        numba.config.CACHE_DIR = os.environ["NUMBA_CACHE_DIR"]
