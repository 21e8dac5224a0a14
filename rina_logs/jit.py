"""The numba decorator of the per-sample kernels: compiled once, cached on disk where a cache directory is writable.

The recurrences of the estimator and the dynamics (the Kalman filter and smoother over time, leg
kinematics, the tiny per-sample solves) run as compiled loops. ``cache=True`` keeps the machine
code in ``NUMBA_CACHE_DIR`` when set, else next to the module (``__pycache__``), else in numba's
user-wide cache directory; where none of these is writable numba refuses to cache at decoration
time, and the kernel is then compiled in memory on its first call in each process instead (a few
seconds in all; benchmarks/estimate_speed.py reports the first call apart from the steady state).

A kernel's compilation defers Ctrl-C (SIGINT) until it is done: numba and llvmlite do not survive an interrupt in
the middle of a compile (a KeyboardInterrupt raised inside llvmlite's ctypes callbacks is printed as "Exception
ignored", the half-built library then fails with "no compiled object yet", and its finalisers print tracebacks
at exit). Deferred, the interrupt arrives a moment later, where the command reports it in one line.
"""

from __future__ import annotations

import signal
import threading
from collections.abc import Callable
from typing import Any, TypeVar, cast

import numba

F = TypeVar("F", bound=Callable[..., Any])

#: Every kernel made by :func:`kernel`, for :func:`compile_stats`.
KERNELS: list[Any] = []


def sigint_deferred(func: F) -> F:
    """Return ``func`` run with Ctrl-C held back in the main thread; a SIGINT meanwhile takes effect when it returns.

    Python-level, not a signal mask: other threads (BLAS, MuJoCo, progress bars) may be the ones the kernel
    delivers SIGINT to, and Python then raises KeyboardInterrupt in the main thread whatever its mask.
    """

    def call(*args: Any, **kwargs: Any) -> Any:
        if threading.current_thread() is not threading.main_thread():
            return func(*args, **kwargs)
        caught: list[int] = []
        previous = signal.signal(signal.SIGINT, lambda signum, frame: caught.append(signum))
        try:
            return func(*args, **kwargs)
        finally:
            signal.signal(signal.SIGINT, previous)
            if caught:
                if callable(previous):  # Python's default handler raises KeyboardInterrupt here
                    previous(signal.SIGINT, None)
                elif previous == signal.SIG_DFL:
                    signal.raise_signal(signal.SIGINT)

    return cast(F, call)


def kernel(func: F) -> F:
    """Return ``func`` compiled by numba in nopython mode, with an on-disk cache when one can be kept."""
    try:
        compiled = numba.njit(cache=True, nogil=True, error_model="numpy")(func)
    except RuntimeError:  # "cannot cache function ...: no locator available" (read-only install, no cache dir)
        compiled = numba.njit(cache=False, nogil=True, error_model="numpy")(func)
    # the dispatcher calls this attribute on a call no compiled signature matches (compile, or load from the cache);
    # calls of a compiled signature do not go through it, so the hot path is untouched
    compiled._compile_for_args = sigint_deferred(compiled._compile_for_args)  # type: ignore[attr-defined]
    KERNELS.append(compiled)
    return cast(F, compiled)


def compile_stats() -> dict[str, int]:
    """Return how many kernel signatures were loaded from the disk cache and how many were compiled."""
    hits = misses = 0
    for k in KERNELS:
        hits += sum(k.stats.cache_hits.values())
        misses += sum(k.stats.cache_misses.values())
    return {"kernels": len(KERNELS), "signatures_from_cache": hits, "signatures_compiled": misses}
