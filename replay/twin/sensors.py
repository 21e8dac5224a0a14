"""A real robot's sensor set written from a twin run: joint positions, raw IMU at its own rate, foot-force counts.

What a Go1 log recorded from the robot's low-level state typically carries (issue 15), unlike the twin's full
ros2-standard set: joint positions only (no velocities, no measured torques), the IMU's accelerometer and gyro with
their biases but no orientation, sampled by the IMU at a lower rate and sample-and-held on the log clock (rows repeat
the previous value exactly), and foot-force sensors in raw counts (an affine map of the force per leg, plus noise),
not newtons. The ground truth (base pose and twist) is kept in ``gt_*`` columns for tests, and the values used
(rate, biases, count gains and offsets) are written to the metadata under ``sensor_set``.

The file is a wide CSV in Run column names (what ``write_log`` writes for ``.csv``), so it imports without a topic
map; the columns it lacks are simply absent.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import numpy.typing as npt

from rina_logs.errors import ConfigError
from rina_logs.files import atomic_write
from rina_logs.replay.twin.csv_writer import _format_rows
from rina_logs.replay.twin.twinlog import T0_NS, TwinLog
from rina_logs.run import CMD_FIELDS, LEGS, WXYZ, XYZ, JSONValue, columns

FloatArray = npt.NDArray[np.float64]
SENSOR_SETS = ("full", "real")


@dataclass(frozen=True)
class RealSensors:
    """How the real sensor set differs from the twin's ideal one (defaults: a Go1-like low-level log).

    imu_rate_hz: rate at which the IMU delivers new samples (the log clock stays at the control rate; in between
        the last sample is held). acc_bias / gyro_bias: constant IMU biases, base frame (m/s², rad/s).
    count_gain / count_offset: per-leg foot sensor counts per newton and counts at zero force (FR FL RR RL).
    count_noise: standard deviation of the counts (white); counts are rounded to integers.
    stamp_jitter_s: standard deviation of each row's stamp about its sample's time (a receive-time stamp; clipped to
        ±0.4 of the control period so the stamps stay in order), s. drop_fraction: share of rows lost (the whole
        row, at random; a real log's dropped messages). Both 0 by default: the stamps on the fixed control grid.
    commanded_torque: also write the torque the controller commanded (``tau_cmd``; a low-level command log has
        it, a state-only recording does not). Off by default.
    """

    imu_rate_hz: float = 250.0
    acc_bias: tuple[float, float, float] = (0.12, -0.08, 0.15)
    gyro_bias: tuple[float, float, float] = (0.004, -0.003, 0.002)
    count_gain: tuple[float, float, float, float] = (2.6, 3.1, 2.2, 2.9)
    count_offset: tuple[float, float, float, float] = (18.0, 42.0, 27.0, 35.0)
    count_noise: float = 3.0
    stamp_jitter_s: float = 0.0
    drop_fraction: float = 0.0
    commanded_torque: bool = False
    seed: int = 0

    def __post_init__(self) -> None:
        if not (np.isfinite(self.imu_rate_hz) and self.imu_rate_hz > 0):
            raise ConfigError(f"sensors: imu_rate_hz={self.imu_rate_hz!r} must be a positive number")
        if min(self.count_gain) <= 0 or self.count_noise < 0:
            raise ConfigError("sensors: count gains must be > 0 and count_noise >= 0")
        if not (np.isfinite(self.stamp_jitter_s) and self.stamp_jitter_s >= 0):
            raise ConfigError(f"sensors: stamp_jitter_s={self.stamp_jitter_s!r} must be a number >= 0")
        if not (np.isfinite(self.drop_fraction) and 0 <= self.drop_fraction < 0.5):
            raise ConfigError(f"sensors: drop_fraction={self.drop_fraction!r} must be in [0, 0.5)")

    def to_json(self) -> dict[str, JSONValue]:
        """Return the values for the log's metadata (ground truth for tests)."""
        return {"name": "real", "imu_rate_hz": self.imu_rate_hz, "acc_bias": list(self.acc_bias),
                "gyro_bias": list(self.gyro_bias), "foot_force_unit": "counts", "count_gain": list(self.count_gain),
                "count_offset": list(self.count_offset), "count_noise": self.count_noise,
                "stamp_jitter_s": self.stamp_jitter_s, "drop_fraction": self.drop_fraction,
                "commanded_torque": self.commanded_torque}  # fmt: skip


def held_rows(t: FloatArray, rate_hz: float) -> npt.NDArray[np.int64]:
    """Return, per log row, the row whose sample the IMU (at ``rate_hz``, first sample at row 0) holds there."""
    tick = np.floor((t - t[0]) * rate_hz + 1e-9)
    first = np.flatnonzero(np.concatenate([[True], np.diff(tick) > 0]))
    out: npt.NDArray[np.int64] = first[np.searchsorted(first, np.arange(len(t)), side="right") - 1]
    return out


def real_sensor_table(log: TwinLog, sensors: RealSensors | None = None) -> tuple[list[str], FloatArray]:
    """Return (column names, values (N, k)) of the real sensor set of ``log`` on its clock (``t_ns`` apart)."""
    s = sensors or RealSensors()
    if len(log) < 2:
        raise ConfigError("a real-sensor log needs at least two samples")
    rng = np.random.default_rng([s.seed, 15])
    hold = held_rows(log.t, s.imu_rate_hz)
    gyro = (log.imu_gyro + np.asarray(s.gyro_bias))[hold]
    acc = (log.imu_acc + np.asarray(s.acc_bias))[hold]
    noise = rng.normal(0.0, s.count_noise, log.foot_force.shape)
    counts = np.round(np.asarray(s.count_offset) + np.asarray(s.count_gain) * log.foot_force + noise)
    blocks: list[tuple[list[str], FloatArray]] = [
        (columns("q"), log.q), (columns("imu_gyro"), gyro), (columns("imu_acc"), acc),
        ([f"cmd_{f}" for f in CMD_FIELDS], log.b_ex), ([f"foot_force_{leg}" for leg in LEGS], counts),
        ([f"gt_pos_{a}" for a in XYZ], log.gt_pos), ([f"gt_quat_{a}" for a in WXYZ], log.gt_quat),
        ([f"gt_linvel_{a}" for a in XYZ], log.gt_linvel), ([f"gt_angvel_{a}" for a in XYZ], log.gt_angvel),
    ]  # fmt: skip
    if s.commanded_torque:
        blocks.append((columns("tau_cmd"), log.tau_cmd))
    names = [c for cols, _ in blocks for c in cols]
    return names, np.hstack([arr for _, arr in blocks])


def irregular_stamps(t: FloatArray, sensors: RealSensors) -> tuple[npt.NDArray[np.int64], FloatArray]:
    """Return the rows kept (the first and last always) and their stamps (s): ``t`` jittered and thinned as
    ``sensors`` says (``t`` itself and every row when both are 0)."""
    if sensors.stamp_jitter_s == 0 and sensors.drop_fraction == 0:
        return np.arange(len(t)), t
    rng = np.random.default_rng([sensors.seed, 16])
    keep = rng.random(len(t)) >= sensors.drop_fraction
    keep[0] = keep[-1] = True
    rows = np.flatnonzero(keep)
    period = float(np.median(np.diff(t))) if len(t) > 1 else 0.0
    jitter = np.clip(rng.normal(0.0, sensors.stamp_jitter_s, rows.size), -0.4 * period, 0.4 * period)
    return rows, np.asarray(t[rows] + jitter, dtype=np.float64)


def write_real_sensors(log: TwinLog, path: str | Path, sensors: RealSensors | None = None, *,
                       overwrite: bool = False) -> Path:  # fmt: skip
    """Write the real sensor set of ``log`` as a wide CSV (atomically); return the path."""
    out = Path(path)
    if out.suffix.lower() != ".csv":
        raise ConfigError(f"the real sensor set is written as CSV; got {out.suffix or 'no extension'!r}", path=out)
    if out.exists() and not overwrite:
        raise ConfigError("output exists (pass overwrite)", path=out)
    s = sensors or RealSensors()
    names, values = real_sensor_table(log, s)
    meta = {**log.metadata, "sensor_set": s.to_json()}
    kept, t_s = irregular_stamps(log.t, s)
    values = values[kept]
    t_ns = T0_NS + np.round(t_s * 1e9).astype(np.int64)  # int64: a float64 would round a 1.7e18 ns stamp
    rows = np.char.add(np.char.add(t_ns.astype(str), ","), _format_rows(values))
    text = "".join(
        (f"# rina_logs: {json.dumps(meta, sort_keys=True)}\n", ",".join(["t_ns", *names]) + "\n",
         "\n".join(rows.tolist()) + "\n")
    )  # fmt: skip
    atomic_write(out, lambda tmp: tmp.write_text(text, encoding="utf-8", newline=""))
    return out
