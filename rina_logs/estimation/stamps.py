"""Irregular stamps: jittered and missing samples put on a uniform grid for the estimator, and the results put back.

A real log's rows are not on a fixed grid: stamps are receive times (jittered by the transport), messages are lost
(missing rows), a slower sensor is held or interleaved. The estimator's pieces all run on a sample period (the
Kalman filter's transition, the Savitzky–Golay derivatives of q, the attitude filter, the calibration windows, the
slip reference), so a segment with irregular stamps is estimated on a uniform grid at the log's period: the median
step, refined by the span over the steps counted in whole periods. Every channel is interpolated linearly in time
from its own rows onto the grid (a sample-and-held sensor from its fresh rows only, so the hold's staircase is not
interpolated into it), the segment is estimated there, and each output is interpolated back onto the Run's own
stamps (quaternions renormalised, contacts re-thresholded). Linear interpolation of a 500 Hz signal errs by
``a dt² / 8``, far below the sensors' noise, and a bridged gap (steps up to ``gap_factor`` periods; longer ones
still split the Run) is a straight line through it, which the filter treats like any other input. Per-step ``dt``
inside each of the three filter implementations would do the same for the filter alone and leave the derivatives
and windows wrong.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt
import pandas as pd

from rina_logs.estimation.sensors import held_rows
from rina_logs.orientation import normalize_quaternions
from rina_logs.run import JSONValue

FloatArray = npt.NDArray[np.float64]

#: a segment whose steps scatter by more than this share of the period (robust σ), or that misses a row, is irregular
JITTER_SHARE = 0.02


@dataclass(frozen=True)
class StampReport:
    """What a segment's stamps look like: period, jitter, missing rows, longest step (s), and the verdict."""

    period_s: float
    jitter_s: float  # robust standard deviation of the steps that are not gaps
    missing_rows: int  # rows the steps longer than 1.5 periods skip, counted in periods
    rows: int
    longest_step_s: float

    @property
    def irregular(self) -> bool:
        """Return whether the segment is estimated on a resampled grid."""
        return self.missing_rows > 0 or self.jitter_s > JITTER_SHARE * self.period_s

    def note(self, a: int, b: int) -> str:
        """Return the Run's note on rows [a, b) estimated on the grid, with the figures."""
        share = self.missing_rows / max(self.missing_rows + self.rows, 1)
        return (f"rows [{a}, {b}): irregular stamps (step jitter σ {1e3 * self.jitter_s:.3f} ms = "
                f"{self.jitter_s / self.period_s:.1%} of the {1e3 * self.period_s:.3f} ms period; {self.missing_rows} "
                f"row(s) missing = {share:.1%}; longest step {1e3 * self.longest_step_s:.1f} ms): estimated on a "
                f"uniform {1 / self.period_s:.1f} Hz grid, results interpolated back to the rows")  # fmt: skip

    def to_json(self) -> dict[str, JSONValue]:
        """Return the record for the estimate stage's metadata (ms and counts)."""
        return {"stamp_period_ms": round(1e3 * self.period_s, 6), "stamp_jitter_ms": round(1e3 * self.jitter_s, 6),
                "stamp_missing_rows": self.missing_rows, "stamp_longest_step_ms": round(1e3 * self.longest_step_s, 4),
                "stamps_resampled": self.irregular}  # fmt: skip


def judge_stamps(t: FloatArray) -> StampReport:
    """Return the stamp report of one segment's times ``t`` (s, increasing)."""
    steps = np.diff(t)
    if steps.size == 0:
        return StampReport(0.0, 0.0, 0, int(t.size), 0.0)
    period = float(np.median(steps))
    if period > 0:
        # lost rows lengthen the median step: count each step in whole periods and divide the span by them
        period = float(t[-1] - t[0]) / float(np.sum(np.maximum(1.0, np.round(steps / period))))
        period = float(t[-1] - t[0]) / float(np.sum(np.maximum(1.0, np.round(steps / period))))
    small = steps[steps < 1.5 * period]
    mad = float(np.median(np.abs(small - np.median(small)))) if small.size else 0.0
    skipped = np.round(steps[steps >= 1.5 * period] / period) - 1 if period > 0 else np.zeros(0)
    return StampReport(period, 1.4826 * mad, int(np.sum(skipped)), int(t.size), float(steps.max()))


def uniform_grid(t: FloatArray, period: float) -> FloatArray:
    """Return the times (s) of a uniform grid of ``period`` from ``t[0]`` to at most ``t[-1]``."""
    n = int(np.floor((t[-1] - t[0]) / period + 1e-9)) + 1
    return np.asarray(np.minimum(t[0] + period * np.arange(n), t[-1]), dtype=np.float64)


def _interp_columns(t: FloatArray, values: FloatArray, grid: FloatArray) -> FloatArray:
    out = np.empty((grid.size, values.shape[1]))
    for j in range(values.shape[1]):
        out[:, j] = np.interp(grid, t, values[:, j])
    return out


def resample_table(table: pd.DataFrame, t: FloatArray, grid: FloatArray, held_groups: list[list[str]],
                   quat_groups: list[list[str]]) -> pd.DataFrame:  # fmt: skip
    """Return ``table``'s numeric columns (one segment's rows, times ``t``) interpolated onto ``grid``.

    Each group of ``held_groups`` (a sensor whose rows may repeat the previous exactly) is interpolated from its fresh
    rows only; each group of ``quat_groups`` (w, x, y, z columns) is sign-aligned, interpolated and renormalised.
    The ``t`` column is the grid; ``t_ns`` the grid in the source clock's nanoseconds.
    """
    numeric = [c for c in table.columns if c not in ("t", "t_ns") and table[c].dtype.kind in "fiub"]
    out: dict[str, FloatArray] = {}
    done: set[str] = set()
    for cols in held_groups:
        values = table[cols].to_numpy(dtype=np.float64)
        fresh = ~held_rows(values)
        res = _interp_columns(t[fresh], values[fresh], grid) if np.count_nonzero(fresh) >= 2 else _interp_columns(
            t, values, grid)  # fmt: skip
        out.update({c: res[:, i] for i, c in enumerate(cols)})
        done.update(cols)
    for cols in quat_groups:
        res = normalize_quaternions(_interp_columns(t, normalize_quaternions(table[cols].to_numpy(np.float64)), grid))
        out.update({c: res[:, i] for i, c in enumerate(cols)})
        done.update(cols)
    rest = [c for c in numeric if c not in done]
    res = _interp_columns(t, table[rest].to_numpy(dtype=np.float64), grid)
    out.update({c: res[:, i] for i, c in enumerate(rest)})
    t0_ns = int(table["t_ns"].iloc[0])
    frame = pd.DataFrame({"t_ns": t0_ns + np.round((grid - t[0]) * 1e9).astype(np.int64), "t": grid,
                          **{c: out[c] for c in numeric}})  # fmt: skip
    return frame


def back_to_rows(grid: FloatArray, values: FloatArray, t: FloatArray, kind: str = "linear") -> FloatArray:
    """Return grid ``values`` (M, k) at the rows' times ``t``: linear, ``"quat"`` (renormalised) or ``"flag"``
    (interpolated, then 1 where at least 0.5, else 0)."""
    res = _interp_columns(grid, normalize_quaternions(values) if kind == "quat" else values, t)
    if kind == "quat":
        return normalize_quaternions(res)
    if kind == "flag":
        return np.asarray(res >= 0.5, dtype=np.float64)
    return res
