"""CPU thread counts for torch that degrade gracefully when other processes compete for the cores.

torch's default (one intra-op thread per core) is fastest on an idle machine, but its OpenMP workers wait at
a barrier after every small kernel: when another CPU-bound process takes one of the cores, every kernel waits
for the descheduled worker, and training slowed 5-25x (issue 14.5: 50 MLP steps 29.4 s with the default
against 5.4 s with one thread). One thread loses little on the small networks trained here
(`benchmarks/train_under_load.py` measures both), so the default is one thread; ``--threads N`` or
``RINA_LOGS_THREADS=N`` asks for more, ``--threads 0`` (or ``RINA_LOGS_THREADS=0``) keeps torch's own default.
"""

from __future__ import annotations

import os

from rina_logs.errors import ConfigError

THREADS_ENV = "RINA_LOGS_THREADS"
DEFAULT_THREADS = 1


def usable_cpus() -> int:
    """Return the number of CPUs this process may run on (its affinity mask, not the machine's count)."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except (AttributeError, OSError):  # not every platform has affinity masks
        return max(1, os.cpu_count() or 1)


def resolve_threads(requested: int | None = None) -> int:
    """Return the intra-op thread count to use: ``requested``, else ``$RINA_LOGS_THREADS``, else 1; 0 = torch's.

    A count above the usable CPUs is capped at them (more threads than cores only oversubscribe).
    """
    source, parameter = "threads", "threads"
    if requested is None:
        env = os.environ.get(THREADS_ENV, "").strip()
        if env:
            source, parameter = THREADS_ENV, ""  # the environment names itself: no CLI option to point at
            try:
                requested = int(env)
            except ValueError:
                raise ConfigError(f"{THREADS_ENV} must be a whole number of threads, got {env!r}") from None
        else:
            requested = DEFAULT_THREADS
    if requested < 0:
        raise ConfigError(f"{source} must be >= 0 (0: torch's default), got {requested}", parameter=parameter or None)
    if requested == 0:
        return 0
    return min(requested, usable_cpus())


def apply_threads(requested: int | None = None) -> int:
    """Return the thread count torch now uses, after setting it from :func:`resolve_threads`."""
    from rina_logs._optional import requires_extra

    with requires_extra("train"):
        import torch

    n = resolve_threads(requested)
    if n:
        torch.set_num_threads(n)
    return int(torch.get_num_threads())
