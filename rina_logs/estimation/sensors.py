"""Real sensor sets: sample-and-held rows, foot-force sensors in raw counts, and a gyro + gravity attitude filter.

A log recorded on the robot's clock repeats a slower sensor's last value until the next one arrives (a Go1 IMU
at 250 Hz in a 500 Hz log: every other row repeats exactly). Such rows carry no new measurement; fed to a filter
as new they put a zero-order-hold delay and staircase into every derivative. Here they are detected (an exact
repeat of the previous row across *all* channels of the sensor — a noisy analogue sensor never repeats six
floats by chance) and replaced by interpolation between the fresh samples.

Foot sensors of Unitree robots report raw counts (an affine map of the force, offset and gain per leg) rather
than newtons. Which one a log holds is decided from the data: in newtons the feet read about zero in swing and
the four feet together carry the robot's weight on average. When not, each leg's counts are split into two
clusters (swing, stance; Otsu's threshold on that leg's own distribution) and contacts come from hysteresis
between the cluster centres; no fixed newton threshold is involved.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from rina_logs.jit import kernel

FloatArray = npt.NDArray[np.float64]
BoolArray = npt.NDArray[np.bool_]

#: below this share of held rows a group is taken as sampled at the log rate (exact repeats are then chance)
HELD_MIN_SHARE = 0.05


def held_rows(values: FloatArray) -> BoolArray:
    """Return a flag per row (N,) that is True where every channel repeats the previous row exactly."""
    out = np.zeros(values.shape[0], dtype=bool)
    if values.shape[0] > 1:
        out[1:] = np.all(values[1:] == values[:-1], axis=1)
    return out


def fill_held(t: FloatArray, values: FloatArray, held: BoolArray) -> FloatArray:
    """Return ``values`` with held rows replaced by linear interpolation (in time) between the fresh rows.

    A fresh row is where the sensor's new sample first appears; rows after the last fresh one keep its value.
    """
    fresh = np.flatnonzero(~held)
    if fresh.size < 2:
        return values.copy()
    out = np.empty_like(values)
    for j in range(values.shape[1]):
        out[:, j] = np.interp(t, t[fresh], values[fresh, j])
    return out


@dataclass(frozen=True)
class HeldReport:
    """What :func:`detect_held` found for one sensor group: share of held rows, its effective rate."""

    share: float
    rate_hz: float
    filled: bool


def detect_held(t: FloatArray, values: FloatArray) -> tuple[FloatArray, HeldReport]:
    """Return the values with sample-and-held rows interpolated (when at least HELD_MIN_SHARE of rows are held) and a
    report."""
    held = held_rows(values)
    share = float(np.mean(held)) if held.size else 0.0
    span = float(t[-1] - t[0]) if t.size > 1 else 0.0
    rate = float((np.count_nonzero(~held) - 1) / span) if span > 0 else 0.0
    if share < HELD_MIN_SHARE:
        return values, HeldReport(share, rate, False)
    return fill_held(t, values, held), HeldReport(share, rate, True)


def otsu_split(x: FloatArray, bins: int = 256) -> tuple[float, float, float]:
    """Return (threshold, low centre, high centre) of the two-cluster split of ``x`` (Otsu: the most between-class
    variance)."""
    finite = x[np.isfinite(x)]
    lo, hi = float(np.min(finite)), float(np.max(finite))
    if hi <= lo:
        return lo, lo, hi
    hist, edges = np.histogram(finite, bins=bins, range=(lo, hi))
    mids = 0.5 * (edges[:-1] + edges[1:])
    w0 = np.cumsum(hist)
    w1 = w0[-1] - w0
    m0 = np.cumsum(hist * mids)
    with np.errstate(divide="ignore", invalid="ignore"):
        mu0 = m0 / w0
        mu1 = (m0[-1] - m0) / w1
        between = w0 * w1 * (mu0 - mu1) ** 2
    k = int(np.nanargmax(np.where((w0 > 0) & (w1 > 0), between, np.nan)))
    thr = float(edges[k + 1])
    return thr, float(np.mean(finite[finite <= thr])), float(np.mean(finite[finite > thr]))


@dataclass(frozen=True)
class FootForceUnits:
    """The foot sensors' unit as judged from the data, and per-leg swing / stance levels in that unit."""

    unit: str  # "N" or "counts"
    low: FloatArray  # (4,) swing-cluster centre per leg
    high: FloatArray  # (4,) stance-cluster centre per leg
    weight_ratio: float  # time-mean of the four readings over the robot's weight (about 1 in newtons)

    def normalised(self, force: FloatArray) -> FloatArray:
        """Return the readings mapped to 0 (swing level) … 1 (stance level) per leg."""
        span = np.where(self.high - self.low > 0, self.high - self.low, 1.0)
        return np.asarray((force - self.low) / span, dtype=np.float64)


def judge_foot_force(force: FloatArray, weight_n: float) -> FootForceUnits:
    """Return whether foot readings (N, 4) are newtons: swing levels within a quarter of a foot's share of the weight
    of zero and the four feet's time-mean between 0.6 and 2 weights (an undeclared payload stays inside); else raw
    counts (a Go1's raw counts are several weights)."""
    split = [otsu_split(force[:, leg]) for leg in range(force.shape[1])]
    low = np.array([s[1] for s in split])
    high = np.array([s[2] for s in split])
    ratio = float(np.nanmean(np.nansum(force, axis=1)) / weight_n) if weight_n > 0 else float("nan")
    newtons = bool(np.all(np.abs(low) < 0.25 * weight_n / 4) and 0.6 < ratio < 2.0)
    return FootForceUnits("N" if newtons else "counts", low, high, ratio)


@kernel
def _mahony(
    gyro: FloatArray, acc: FloatArray, dt: float, kp: float, q0: FloatArray, out: FloatArray
) -> None:  # pragma: no cover
    w, x, y, z = q0[0], q0[1], q0[2], q0[3]
    for k in range(gyro.shape[0]):
        ax, ay, az = acc[k, 0], acc[k, 1], acc[k, 2]
        norm = np.sqrt(ax * ax + ay * ay + az * az)
        ex = ey = ez = 0.0
        if norm > 0:
            ax, ay, az = ax / norm, ay / norm, az / norm
            # gravity direction (world +z) in the body frame: third row of R
            vx, vy, vz = 2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)
            ex, ey, ez = ay * vz - az * vy, az * vx - ax * vz, ax * vy - ay * vx
        gx, gy, gz = gyro[k, 0] + kp * ex, gyro[k, 1] + kp * ey, gyro[k, 2] + kp * ez
        hx, hy, hz = 0.5 * gx * dt, 0.5 * gy * dt, 0.5 * gz * dt
        w, x, y, z = (w - x * hx - y * hy - z * hz, x + w * hx + y * hz - z * hy,
                      y + w * hy - x * hz + z * hx, z + w * hz + x * hy - y * hx)  # fmt: skip
        norm = np.sqrt(w * w + x * x + y * y + z * z)
        w, x, y, z = w / norm, x / norm, y / norm, z / norm
        out[k, 0], out[k, 1], out[k, 2], out[k, 3] = w, x, y, z


def mahony(gyro: FloatArray, acc: FloatArray, dt: float, q0_wxyz: FloatArray,
           time_constant_s: float = 2.0) -> FloatArray:  # fmt: skip
    """Return orientations (N, 4): the gyro integrated, roll and pitch pulled toward the accelerometer's gravity.

    A Mahony complementary filter (proportional term only): the gravity correction acts over ``time_constant_s``,
    long against a trot's accelerations (they average out) and short against the gyro's drift. Yaw is the
    gyro's alone (no magnetometer), starting at 0.
    """
    out = np.empty((gyro.shape[0], 4))
    _mahony(np.ascontiguousarray(gyro, dtype=np.float64), np.ascontiguousarray(acc, dtype=np.float64), float(dt),
            1.0 / time_constant_s, np.ascontiguousarray(q0_wxyz, dtype=np.float64), out)  # fmt: skip
    return out
