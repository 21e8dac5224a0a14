"""Time alignment: put every topic onto the joint-state clock, count what arrived wrong, never bridge gaps.

Continuous signals are interpolated linearly, quaternions by slerp, commands by zero-order hold.
A stretch where a topic is silent for more than ``max_gap`` of its own sample periods is a gap:
it is recorded and the clock samples inside it get NaN, never an interpolated value.
Duplicated and out-of-order messages are counted in :class:`TopicStats`; the resampler uses the
sorted, de-duplicated stamps so that counting them is the only thing done about them.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from rina_logs.run import GapInfo, TopicStats
from rina_logs.spatial import quat_rotate as quat_rotate  # its old home (the importers and the twin's writers share it)

IntArray = npt.NDArray[np.int64]
FloatArray = npt.NDArray[np.float64]
BoolArray = npt.NDArray[np.bool_]
INTERP_KINDS = ("linear", "slerp", "hold")


@dataclass
class CleanStamps:
    """Sorted, de-duplicated stamps of one topic, the rows that hold them, and what was wrong."""

    t_ns: IntArray  # strictly increasing
    rows: IntArray  # index into the topic's arrival-order arrays
    stats: TopicStats
    period_ns: float  # median sample period (inf for fewer than two samples)


def clean_stamps(topic: str, t_ns: npt.ArrayLike) -> CleanStamps:
    """Return the topic's stamps sorted and de-duplicated (first arrival kept) with counts of what was fixed."""
    t = np.asarray(t_ns, dtype=np.int64)
    n = len(t)
    if n > 1 and bool(np.all(t[1:] > t[:-1])):  # in order without duplicates (the usual case): nothing to sort
        out_of_order, rows, clean, dup = 0, np.arange(n), t, np.zeros(0, dtype=bool)
    else:
        out_of_order = int(np.count_nonzero(t[1:] < np.maximum.accumulate(t)[:-1])) if n > 1 else 0
        order = np.argsort(t, kind="stable")
        ts = t[order]
        dup = np.concatenate([[False], ts[1:] == ts[:-1]]) if n else np.zeros(0, dtype=bool)
        del ts
        rows = order[~dup]
        clean = t[rows]
    steps = np.diff(clean)
    period = float(np.median(steps)) if len(steps) else float("inf")
    dropped = int(np.sum(np.maximum(np.rint(steps / period) - 1, 0))) if len(steps) else 0
    duration = (clean[-1] - clean[0]) * 1e-9 if n > 1 else 0.0
    rate = (len(clean) - 1) / duration if duration > 0 else 0.0
    stats = TopicStats(
        topic=topic,
        count=n,
        rate_hz=round(rate, 6),
        dropped=dropped,
        duplicates=int(np.count_nonzero(dup)),
        out_of_order=out_of_order,
    )
    return CleanStamps(t_ns=clean, rows=rows, stats=stats, period_ns=period)


def find_gaps(topic: str, clean: CleanStamps, max_gap: int) -> list[GapInfo]:
    """Return the stretches where the topic skipped more than ``max_gap`` samples."""
    t = clean.t_ns
    if len(t) < 2 or not np.isfinite(clean.period_ns):
        return []
    missing = np.rint(np.diff(t) / clean.period_ns).astype(np.int64) - 1
    idx = np.flatnonzero(missing > max_gap)
    return [
        GapInfo(topic=topic, start_t_ns=int(t[i]), end_t_ns=int(t[i + 1]), missing_samples=int(missing[i])) for i in idx
    ]


def gap_mask(t_dst: IntArray, gaps: list[GapInfo]) -> BoolArray:
    """Return True for destination stamps strictly inside any gap."""
    mask = np.zeros(len(t_dst), dtype=bool)
    for g in gaps:
        mask |= (t_dst > g.start_t_ns) & (t_dst < g.end_t_ns)
    return mask


def resample(clean: CleanStamps, values: FloatArray, t_dst: IntArray, kind: str, gaps: list[GapInfo]) -> FloatArray:
    """Return ``values`` (arrival order, (n, k)) on ``t_dst``: NaN in gaps and beyond one period past the ends.

    A destination stamp equal to a source stamp gets that sample bit-exactly, whatever the kind.
    """
    src = np.asarray(values, dtype=np.float64)
    if len(clean.rows) != len(src) or np.any(clean.rows != np.arange(len(src))):
        src = src[clean.rows]
    if src.ndim == 1:
        src = src[:, None]
    return resample_sorted(clean.t_ns, clean.period_ns, lambda lo, hi: src[lo:hi], src.shape[1], t_dst, kind, gaps)


Fetch = Callable[[int, int], FloatArray]  # rows lo:hi of a topic's values in clean (sorted) order


def resample_sorted(
    src_t: IntArray, period_ns: float, fetch: Fetch, k: int, t_dst: IntArray, kind: str, gaps: list[GapInfo]
) -> FloatArray:
    """Return a topic's values on ``t_dst``, reading through ``fetch`` only the source rows ``t_dst`` needs.

    ``src_t`` and ``period_ns`` are the whole topic's clean stamps and period, so one window of the
    clock gets exactly the values (bit for bit) that resampling the whole log gives at those stamps.
    """
    if kind not in INTERP_KINDS:
        raise ValueError(f"unknown interpolation {kind!r}; known: {INTERP_KINDS}")
    n = len(src_t)
    out = np.full((len(t_dst), k), np.nan)
    if n == 0 or len(t_dst) == 0:
        return out
    if n == 1:
        out[:] = fetch(0, 1)[0]
        return out
    right = np.searchsorted(src_t, t_dst, side="right")
    prev = np.clip(right - 1, 0, n - 1)
    i = np.clip(right - 1, 0, n - 2)
    lo = int(min(prev.min(), i.min()))
    src = fetch(lo, int(max(prev.max(), i.max() + 1)) + 1)  # the rows this window needs, from row lo on
    if kind == "hold":
        out = src[prev - lo].copy()
    else:
        u = ((t_dst - src_t[i]) / (src_t[i + 1] - src_t[i]).astype(np.float64)).clip(0.0, 1.0)
        a, b = src[i - lo], src[i + 1 - lo]
        out = _slerp(a, b, u) if kind == "slerp" else a + u[:, None] * (b - a)
    exact = src_t[prev] == t_dst
    out[exact] = src[prev[exact] - lo]
    tol = period_ns
    outside = (t_dst < src_t[0] - tol) | (t_dst > src_t[-1] + tol)
    before = (t_dst < src_t[0]) & ~outside
    if before.any():  # these stamps have prev == 0, so lo == 0
        out[before] = src[0]
    after = (t_dst > src_t[-1]) & ~outside
    if after.any():  # these have prev == n - 1, the last row fetched
        out[after] = src[n - 1 - lo]
    out[outside | gap_mask(t_dst, gaps)] = np.nan
    return out


def _slerp(q0: FloatArray, q1: FloatArray, u: FloatArray) -> FloatArray:
    """Return the spherical interpolation of unit quaternions row by row (shortest arc)."""
    dot = np.sum(q0 * q1, axis=1)
    q1 = np.where(dot[:, None] < 0, -q1, q1)
    dot = np.abs(dot).clip(-1.0, 1.0)
    theta = np.arccos(dot)
    sin_t = np.sin(theta)
    near = sin_t < 1e-9
    safe = np.where(near, 1.0, sin_t)
    w0 = np.where(near, 1.0 - u, np.sin((1.0 - u) * theta) / safe)
    w1 = np.where(near, u, np.sin(u * theta) / safe)
    q = w0[:, None] * q0 + w1[:, None] * q1
    norm = np.linalg.norm(q, axis=1, keepdims=True)
    return np.asarray(q / np.where(norm > 0, norm, 1.0), dtype=np.float64)
