"""One BLAS/OpenMP thread around numerical work whose result must not depend on the machine it ran on.

A multi-threaded BLAS splits a sum into per-thread parts and adds them in another order, so the last bit of a
result depends on the thread count. A closed-loop twin run amplifies that bit into a different trajectory.
Dask's nanny gives its workers one thread; ``one_blas_thread`` gives every other caller (the serial batch, a
notebook calling ``rl.compare``) the same, so a run is reproducible bit for bit wherever it runs.
"""

from __future__ import annotations

import functools
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from typing import ParamSpec, TypeVar

P = ParamSpec("P")
R = TypeVar("R")


@contextmanager
def blas_threads(limit: int = 1) -> Iterator[None]:
    """Yield with the BLAS and OpenMP pools of this process limited to ``limit`` threads; restore them after."""
    from threadpoolctl import threadpool_limits

    with threadpool_limits(limits=limit):
        yield


def one_blas_thread(func: Callable[P, R]) -> Callable[P, R]:
    """Return ``func`` wrapped to run with one BLAS/OpenMP thread (see the module docstring for why)."""

    @functools.wraps(func)
    def wrapper(*args: P.args, **kwargs: P.kwargs) -> R:
        with blas_threads(1):
            return func(*args, **kwargs)

    return wrapper


__all__ = ["blas_threads", "one_blas_thread"]
