"""A real dask cluster on 127.0.0.1 for the execution tests: one scheduler and two worker processes."""

from __future__ import annotations

import sys
from collections.abc import Iterator
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent))
from helpers import Cluster, start_cluster


@pytest.fixture(scope="module")
def cluster(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Cluster]:
    """Return a module-wide scheduler with two workers, stopped after the module's tests."""
    c = start_cluster(tmp_path_factory.mktemp("cluster"))
    yield c
    c.stop()


# The tests that start real dask processes (a scheduler and two workers: ~5 s to start, 10-30 s a test on 2
# cores) are the acceptance tier, which CI runs after `make test`; the serial, URL, resume and task-size tests of
# the same verbs stay in `make test`.
REAL_CLUSTER_TESTS = ("test_worker_killed_mid_task_batch_completes",)


@pytest.hookimpl(tryfirst=True)
def pytest_collection_modifyitems(items: list[pytest.Item]) -> None:
    """Put every test of this folder that uses a real cluster in the acceptance tier."""
    here = Path(__file__).resolve().parent
    for item in items:
        if here not in item.path.resolve().parents:
            continue  # this hook sees the whole session's items
        uses_cluster = "cluster" in getattr(item, "fixturenames", ())
        if uses_cluster or item.name in REAL_CLUSTER_TESTS:
            item.add_marker(pytest.mark.acceptance)
