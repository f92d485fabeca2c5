"""numba's on-disk cache, outside the source tree (nothing here compiles).

DVC hashes drwlc/ as a stage dependency: numba's default cache (__pycache__ beside the source)
must never be used, so both the marcher and its kernels point numba here before any kernel is
decorated.

The cache is found by the kernels' source itself, not by where it lies: numba files a module's
compiled kernels under a folder named from the module's directory path, so every clone (and
each of the test suite's copies of the repository) compiled them again, about a minute each;
here the folder is named from the file's content, so any copy of the same source loads them.
numba checks each entry against the file's content hash as it always does.
"""

from __future__ import annotations

import hashlib
import os
from pathlib import Path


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
    from numba.core.caching import CacheImpl

    locator = _content_locator()
    if locator not in CacheImpl._locator_classes:
        CacheImpl._locator_classes.insert(0, locator)


def content_subpath(py_file: str | Path) -> str:
    """The cache folder of a source file: its name and its content's hash, whatever its path."""
    digest = hashlib.sha256(Path(py_file).read_bytes()).hexdigest()[:24]
    return f"{Path(py_file).stem}_{digest}"


_LOCATOR = None


def _content_locator():
    """numba's user-directory locator (NUMBA_CACHE_DIR) with `content_subpath` for the folder."""
    global _LOCATOR
    if _LOCATOR is None:
        from numba.core.caching import UserProvidedCacheLocator

        class ContentCacheLocator(UserProvidedCacheLocator):
            @classmethod
            def get_suitable_cache_subpath(cls, py_file):
                return content_subpath(py_file)

        _LOCATOR = ContentCacheLocator
    return _LOCATOR
