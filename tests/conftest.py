"""Shared test set-up."""

import pytest
import torch


@pytest.fixture(autouse=True, scope="session")
def one_torch_thread():
    """One torch thread for the whole suite: the tensors are small, and on 2 shared cores two
    OpenMP threads spin against each other and run many times slower."""
    before = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(before)


# The slowest files first: `make test` runs pytest-xdist with --dist loadfile, which hands files to
# the two workers in collection order, and a slow file handed out last becomes the suite's tail.
SLOW_FIRST = ("test_pipeline.py", "test_folder_capture_pipeline.py")


def pytest_collection_modifyitems(session, config, items):
    def rank(item) -> int:
        return SLOW_FIRST.index(item.path.name) if item.path.name in SLOW_FIRST else len(SLOW_FIRST)

    items.sort(key=rank)  # stable: every file keeps its tests' order
