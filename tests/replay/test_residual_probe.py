"""The go1 loop's residual probe takes the base's linear acceleration from the accelerometer, as the real robot does.

The go1 preset's controller runs on a base-velocity estimate with lag and correlated noise. The step difference of
that estimate is an acceleration noise of several m/s², which a_act turns into several N·m on every joint; the paper
measures p̈ with the IMU (Sec. III). A standing robot without payload shows it: what the loop measures as residual
is small with the accelerometer and several N·m with the differenced estimate.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from rina_logs.errors import ConfigError
from rina_logs.replay.closed_loop import RecordingCompensator
from rina_logs.replay.twin import presets
from rina_logs.replay.twin.presets import TwinPreset, get_preset
from rina_logs.replay.twin.scenarios import Scenario
from rina_logs.replay.twin.sim import simulate


def _residual_spread(monkeypatch: pytest.MonkeyPatch, base_acc: str) -> np.ndarray:
    """Return per joint the rms of y(t) − its mean over 0.5–2 s of a standing 0 lb go1 run, probe ``base_acc``."""
    go1 = get_preset("go1")
    monkeypatch.setitem(presets.TWIN_PRESETS, "go1", dataclasses.replace(go1, residual_base_acc=base_acc))
    rec = RecordingCompensator()
    log = simulate(Scenario("stand", payload="0lb", profile="stand", twin="go1"), duration=2.0, compensator=rec, seed=0)
    assert not log.fell
    t = np.array([r[0] for r in rec.rows[1:]])
    y = np.array([r[1][-12:] for r in rec.rows[1:]])[t >= 0.5]
    return np.asarray(np.sqrt(((y - y.mean(axis=0)) ** 2).mean(axis=0)))


def test_go1_probe_reads_the_accelerometer_and_its_residual_is_quiet(monkeypatch: pytest.MonkeyPatch) -> None:
    assert get_preset("go1").residual_base_acc == "imu"
    assert get_preset("legacy").residual_base_acc == "diff"  # legacy results reproduce as recorded
    imu = _residual_spread(monkeypatch, "imu")
    diff = _residual_spread(monkeypatch, "diff")
    assert diff.mean() > 2.0  # several N·m from differencing a lagged, noisy velocity estimate
    assert imu.mean() < 0.4 * diff.mean()  # measured 1.3 against 4.5 N·m; what is left is mostly the joint PD
    assert (imu < diff).all()


def test_unknown_probe_acceleration_source_is_refused() -> None:
    with pytest.raises(ConfigError, match="residual_base_acc 'gps' unknown; known: imu, diff"):
        TwinPreset("x", "x", residual_base_acc="gps")
