"""numba's cache is found by the kernels' content: a copy of the same source elsewhere loads it."""

import importlib.util
import sys

from drwlc.nerf.numba_cache import content_subpath, use_cache_dir

SOURCE = '''
from drwlc.nerf.numba_cache import use_cache_dir
use_cache_dir()
from numba import njit


@njit(cache=True)
def twice(x):
    return 2 * x
'''


def _load(path, name):
    spec = importlib.util.spec_from_file_location(name, path)
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module
    spec.loader.exec_module(module)
    return module


def test_a_copy_of_the_same_source_elsewhere_loads_the_compiled_kernel(tmp_path, monkeypatch):
    monkeypatch.setenv("NUMBA_CACHE_DIR", str(tmp_path / "cache"))
    import numba

    monkeypatch.setattr(numba.config, "CACHE_DIR", str(tmp_path / "cache"))
    use_cache_dir()
    files = []
    for where in ("clone_a", "clone_b"):
        (tmp_path / where).mkdir()
        files.append(tmp_path / where / "toy_kernels.py")
        files[-1].write_text(SOURCE)
    first = _load(files[0], "toy_kernels_a")
    assert first.twice(21) == 42 and first.twice.stats.cache_misses  # compiled, and saved
    second = _load(files[1], "toy_kernels_b")
    assert second.twice(21) == 42
    assert second.twice.stats.cache_hits and not second.twice.stats.cache_misses  # loaded, not compiled
    assert content_subpath(files[0]) == content_subpath(files[1])


def test_other_source_gets_another_folder(tmp_path):
    a, b = tmp_path / "k.py", tmp_path / "other" / "k.py"
    b.parent.mkdir()
    a.write_text(SOURCE)
    b.write_text(SOURCE.replace("2 * x", "3 * x"))
    assert content_subpath(a) != content_subpath(b) and content_subpath(a).startswith("k_")
