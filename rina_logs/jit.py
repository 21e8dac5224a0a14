"""The numba decorator of the per-sample kernels: compiled once, cached on disk where a cache directory is writable.

The recurrences of the estimator and the dynamics (the Kalman filter and smoother over time, leg
kinematics, the tiny per-sample solves) run as compiled loops. ``cache=True`` keeps the machine
code in ``NUMBA_CACHE_DIR`` when set, else next to the module (``__pycache__``), else in numba's
user-wide cache directory; where none of these is writable numba refuses to cache at decoration
time, and the kernel is then compiled in memory on its first call in each process instead (a few
seconds in all; benchmarks/estimate_speed.py reports the first call apart from the steady state).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, TypeVar, cast

import numba

F = TypeVar("F", bound=Callable[..., Any])

#: Every kernel made by :func:`kernel`, for :func:`compile_stats`.
KERNELS: list[Any] = []


def kernel(func: F) -> F:
    """Return ``func`` compiled by numba in nopython mode, with an on-disk cache when one can be kept."""
    try:
        compiled = numba.njit(cache=True, nogil=True, error_model="numpy")(func)
    except RuntimeError:  # "cannot cache function ...: no locator available" (read-only install, no cache dir)
        compiled = numba.njit(cache=False, nogil=True, error_model="numpy")(func)
    KERNELS.append(compiled)
    return cast(F, compiled)


def compile_stats() -> dict[str, int]:
    """Return how many kernel signatures were loaded from the disk cache and how many were compiled."""
    hits = misses = 0
    for k in KERNELS:
        hits += sum(k.stats.cache_hits.values())
        misses += sum(k.stats.cache_misses.values())
    return {"kernels": len(KERNELS), "signatures_from_cache": hits, "signatures_compiled": misses}
