"""Parameters of the estimation stage: one validated dataclass, recorded verbatim in the Run's metadata."""

from __future__ import annotations

import dataclasses
import tomllib
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from rina_logs.errors import ConfigError
from rina_logs.estimation.kalman import KalmanConfig
from rina_logs.run import JSONValue


@dataclass(frozen=True)
class EstimateConfig:
    """Everything the estimator uses besides the data.

    sg_window_s / sg_order: Savitzky–Golay window (s, rounded to an odd sample count) and polynomial
        order of the zero-phase differentiation of joint velocities (and of q when dq is missing).
    acc_window_s: window of the differentiation of the smoothed base velocity and the gyro.
    force_on_n / force_off_n: contact hysteresis on foot force, N (measured, or estimated from torques).
    height_on_m / height_off_m: contact hysteresis on foot height above the lowest foot, m (kinematics
        only, when the log has neither foot forces nor torques).
    gap_factor: a time step longer than this many nominal periods splits the Run into segments; shorter irregular
        steps (jittered stamps, a few missing rows) are bridged on a uniform grid (:mod:`.stamps`).
    foot_radius_m: radius of the round feet (Go1: the 0.02 m foot spheres of go1.xml). A planted round
        foot rolls: its centre moves by about r·ω_leg (≈ 0.03 m/s in a 0.5 m/s trot) while the point
        at the bottom of the sphere stays put, so kinematics and contact forces use that point. 0: point feet.
    kalman: base filter noise (see :class:`KalmanConfig`).
    causal_only: report the causal filter as the estimate (no smoother); the accelerations derived
        from it are still zero-phase derivatives.
    calibrate: learn a leg-odometry scale, accelerometer bias and gyro bias from the log itself
        (:mod:`.calibration`; whole log for the smoother, windows so far for the causal filter).
    slip_gate: leave stance feet whose implied velocity departs from the IMU / other-feet reference out of the
        filter's velocity updates and the calibration (:mod:`.slip`).
    imu_tilt: with ``calibrate``, fit the IMU's mounting tilt (roll, pitch against the trunk) from the stance
        feet's plane and rotate the IMU readings and attitude into the trunk frame when it is significant
        (:mod:`.mount`; assumes level ground on average, so switch it off for a log on a constant slope).
    acc_scale: with ``calibrate``, fit the accelerometer's gravity-axis (z) scale from the mean vertical specific
        force and divide it out when it passes the held-out test (:mod:`.accscale`; x / y are not observable).
    calib_window_s: window of that fit (each window has its own unknown start velocity).
    attitude_time_constant_s: gravity correction of the gyro + accelerometer attitude filter used when
        the log has no IMU orientation.
    count_on / count_off: contact hysteresis on foot sensors in raw counts, as fractions of each leg's
        swing-to-stance span (levels found per leg from the data).
    """

    sg_window_s: float = 0.03
    sg_order: int = 2
    acc_window_s: float = 0.03
    force_on_n: float = 12.0
    force_off_n: float = 6.0
    height_on_m: float = 0.015
    height_off_m: float = 0.03
    gap_factor: float = 10.0
    foot_radius_m: float = 0.02
    kalman: KalmanConfig = field(default_factory=KalmanConfig)
    causal_only: bool = False
    calibrate: bool = True
    slip_gate: bool = True
    imu_tilt: bool = True
    acc_scale: bool = True
    calib_window_s: float = 2.0
    attitude_time_constant_s: float = 2.0
    count_on: float = 0.3
    count_off: float = 0.15

    def __post_init__(self) -> None:
        for name in (
            "sg_window_s",
            "acc_window_s",
            "force_on_n",
            "height_off_m",
            "gap_factor",
            "calib_window_s",
            "attitude_time_constant_s",
            "count_on",
        ):
            value = getattr(self, name)
            if not (isinstance(value, int | float) and np.isfinite(value) and value > 0):
                raise ConfigError(f"estimate.{name} must be a positive number, got {value!r}")
        if not (isinstance(self.sg_order, int) and 1 <= self.sg_order <= 5):
            raise ConfigError(f"estimate.sg_order must be an integer in 1..5, got {self.sg_order!r}")
        if not 0 <= self.force_off_n < self.force_on_n:
            raise ConfigError(
                f"estimate.force_off_n ({self.force_off_n}) must be >= 0 and below force_on_n ({self.force_on_n})"
            )
        if not 0 <= self.count_off < self.count_on < 1:
            raise ConfigError(
                f"estimate.count_off ({self.count_off}) and count_on ({self.count_on}) must satisfy "
                "0 <= count_off < count_on < 1 (fractions of each leg's swing-to-stance span)"
            )
        if not 0 <= self.height_on_m < self.height_off_m:
            raise ConfigError(
                f"estimate.height_on_m ({self.height_on_m}) must be >= 0 and below height_off_m ({self.height_off_m})"
            )
        if not (np.isfinite(self.foot_radius_m) and 0 <= self.foot_radius_m < 0.2):
            raise ConfigError(f"estimate.foot_radius_m must be in [0, 0.2) m, got {self.foot_radius_m!r}")
        if self.gap_factor <= 1:
            raise ConfigError(f"estimate.gap_factor must be > 1, got {self.gap_factor!r}")

    @classmethod
    def from_toml(cls, path: str | Path) -> EstimateConfig:
        """Return the configuration of a TOML file: EstimateConfig keys at top level, a ``[kalman]`` table."""
        p = Path(path)
        try:
            raw = tomllib.loads(p.read_text())
        except (OSError, tomllib.TOMLDecodeError) as err:
            raise ConfigError(f"cannot read estimation config: {err}", path=p) from err
        kalman_raw = raw.pop("kalman", {})
        if not isinstance(kalman_raw, dict):
            raise ConfigError("[kalman] must be a table", path=p)
        for where, keys, known in (("", raw, cls), ("kalman.", kalman_raw, KalmanConfig)):
            names = {f.name for f in dataclasses.fields(known)} - {"kalman"}
            unknown = sorted(set(keys) - names)
            if unknown:
                raise ConfigError(f"unknown key(s) {[where + k for k in unknown]}; known: {sorted(names)}", path=p)
        try:
            return cls(**raw, kalman=KalmanConfig(**kalman_raw))
        except ConfigError as err:
            raise ConfigError(err.detail, path=p) from err

    def window(self, seconds: float, rate_hz: float) -> int:
        """Return the odd sample count of a window of ``seconds`` at ``rate_hz``, at least sg_order + 2."""
        n = max(round(seconds * rate_hz), self.sg_order + 2)
        return n if n % 2 else n + 1

    def params(self) -> dict[str, JSONValue]:
        """Return the parameters as a JSON-ready dict (for StageInfo)."""
        out: dict[str, JSONValue] = {}
        for key, value in dataclasses.asdict(self).items():
            out[key] = value
        return out
