"""A real recording's sensor set, every deficiency at once, through the CLI with the defaults (issue 15).

Joint positions only (no velocities), foot sensors in raw counts, no IMU orientation, a biased IMU at 250 Hz
sample-and-held on the log clock, jittered stamps with lost rows, and an IMU mounted 2° roll, −3° pitch off the
trunk: ``import``, ``estimate`` and ``diagnose`` with no flags, with the commanded torques and without them.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from rina_logs.cli import main
from rina_logs.run import read_run

pytestmark = pytest.mark.acceptance  # ~2 min on the shared machine: an 8 s twin log, a diagnosis


def test_a_real_recording_imports_estimates_and_diagnoses_without_flags(tmp_path: Path) -> None:
    from rina_logs.replay.twin.effects import parse_effect
    from rina_logs.replay.twin.scenarios import get_scenario
    from rina_logs.replay.twin.sensors import RealSensors, write_real_sensors
    from rina_logs.replay.twin.sim import simulate

    tilt = parse_effect("imu_mount_tilt:roll=2,pitch=-3", declared=False)
    log = simulate(get_scenario("mount").with_overrides(twin="legacy", effects=(tilt,)), duration=8.0, seed=0)
    sensors = RealSensors(stamp_jitter_s=0.0003, drop_fraction=0.1, commanded_torque=True)
    raw = write_real_sensors(log, tmp_path / "walk.csv", sensors)
    assert main(["import", str(raw), "--out", str(tmp_path / "runs")]) == 0
    assert main(["estimate", str(tmp_path / "runs"), "--out", str(tmp_path / "est")]) == 0
    run = read_run(tmp_path / "est" / "walk.parquet")
    notes = "\n".join(run.meta.notes)
    for said in ("irregular stamps", "sample-and-held", "raw sensor counts", "no IMU orientation",
                 "no joint velocities", "IMU frame tilted"):  # fmt: skip
        assert said in notes, said
    keep = (run.t > 0.5) & np.isfinite(run.array("est_linvel")).all(axis=1)
    err = run.array("est_linvel")[keep] - run.array("gt_linvel")[keep]
    assert float(np.sqrt(np.mean(np.sum(err**2, axis=1)))) <= 0.05
    assert main(["diagnose", str(tmp_path / "est" / "walk.parquet"), "--out", str(tmp_path / "diag")]) == 0
    results = json.loads((tmp_path / "diag" / "results.json").read_text())
    record = results["runs"][0]
    assert record["confidence"] == "low" and any("raw counts" in w for w in record["warnings"])
    effects = {e["effect"]: e for e in record["estimation_effects"]}
    tilt_found = effects["imu_mount_tilt"]
    # found, against the reference attitude: what is left of the trunk's attitude error is a fraction of a degree
    # (its value also carries the accelerometer bias's share, b / g, which roll and pitch cannot tell from a tilt)
    assert tilt_found["found"] and tilt_found["heldout_after"] < 0.5 < 3.0 < tilt_found["heldout_before"]
    assert "gt_quat" in tilt_found["heldout_metric"]
    assert "imu_mount_tilt" in (tmp_path / "diag" / "report.md").read_text()

    # the same recording without the commanded torques (a state-only log): the estimation effects alone, said so
    (tmp_path / "state").mkdir()
    bare = write_real_sensors(
        log, tmp_path / "state" / "walk.csv", RealSensors(stamp_jitter_s=0.0003, drop_fraction=0.1)
    )
    assert main(["diagnose", str(bare), "--out", str(tmp_path / "diag_state")]) == 0  # a raw log: imported, estimated
    state = json.loads((tmp_path / "diag_state" / "results.json").read_text())["runs"][0]
    assert state["effects"] == [] and state["dynamic_effects"] == "not fitted (no tau_cmd)"
    assert state["confidence"] == "low" and "no commanded torques" in state["warnings"][0]
    tilt_state = {e["effect"]: e for e in state["estimation_effects"]}["imu_mount_tilt"]
    assert tilt_state["found"] and tilt_state["value"] == pytest.approx(tilt_found["value"], abs=0.05)
    report = (tmp_path / "diag_state" / "report.md").read_text()
    assert "no commanded torques" in report and "imu_mount_tilt" in report
