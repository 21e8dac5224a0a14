"""Time alignment: linear / slerp / hold, gaps left as NaN and recorded, bad stamps counted and never hidden."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from rina_logs.importers.align import clean_stamps, find_gaps, quat_rotate, resample
from rina_logs.importers.pipeline import import_log
from rina_logs.importers.presets import get_preset
from rina_logs.replay.twin.writers import LogStreams, write_log
from rina_logs.run import read_run, write_run


def test_clean_stamps_counts_duplicates_out_of_order_and_drops() -> None:
    clean = clean_stamps("/x", [0, 10, 20, 20, 15, 30, 50, 60])
    assert clean.t_ns.tolist() == [0, 10, 15, 20, 30, 50, 60]
    s = clean.stats
    assert (s.count, s.duplicates, s.out_of_order) == (8, 1, 1)
    assert clean.period_ns == 10.0
    assert s.dropped == 1  # 30 -> 50 skips one 10 ns sample


def test_linear_slerp_and_hold() -> None:
    src = clean_stamps("/s", np.array([0, 100, 200]))
    dst = np.array([0, 50, 100, 150, 200], dtype=np.int64)
    lin = resample(src, np.array([[0.0], [1.0], [3.0]]), dst, "linear", [])
    np.testing.assert_array_equal(lin[:, 0], [0.0, 0.5, 1.0, 2.0, 3.0])
    held = resample(src, np.array([[0.0], [1.0], [3.0]]), dst, "hold", [])
    np.testing.assert_array_equal(held[:, 0], [0.0, 0.0, 1.0, 1.0, 3.0])
    half = np.sqrt(0.5)
    quats = np.array([[1.0, 0, 0, 0], [half, 0, 0, half], [0.0, 0, 0, 1.0]])  # 0, 90, 180 deg about z
    mid = resample(src, quats, dst, "slerp", [])
    np.testing.assert_allclose(mid[1], [np.cos(np.pi / 8), 0, 0, np.sin(np.pi / 8)], atol=1e-15)
    np.testing.assert_array_equal(mid[[0, 2, 4]], quats)  # at source stamps: the sample itself
    # beyond one period past the ends: NaN, never extrapolated
    far = resample(src, np.array([[0.0], [1.0], [3.0]]), np.array([-150, 350], dtype=np.int64), "linear", [])
    assert np.isnan(far).all()


def test_gap_longer_than_max_gap_is_recorded_and_nan() -> None:
    t = np.concatenate([np.arange(0, 100, 10), np.arange(300, 400, 10)]).astype(np.int64)
    clean = clean_stamps("/imu", t)
    gaps = find_gaps("/imu", clean, max_gap=5)
    assert [(g.start_t_ns, g.end_t_ns, g.missing_samples) for g in gaps] == [(90, 300, 20)]
    dst = np.arange(0, 400, 10, dtype=np.int64)
    out = resample(clean, t[:, None].astype(float), dst, "linear", gaps)
    inside = (dst > 90) & (dst < 300)
    assert np.isnan(out[inside]).all() and not np.isnan(out[~inside]).any()
    assert find_gaps("/imu", clean, max_gap=25) == []  # a looser threshold: no gap


def test_quat_rotate_body_to_world() -> None:
    half = np.sqrt(0.5)
    np.testing.assert_allclose(quat_rotate([[half, 0, 0, half]], [[1.0, 0, 0]]), [[0, 1.0, 0]], atol=1e-15)


def _drop_imu(s: LogStreams, lo: int, hi: int) -> LogStreams:
    keep = np.ones(len(s.imu_t_ns), dtype=bool)
    keep[lo:hi] = False
    return LogStreams(**{**s.__dict__, "imu_t_ns": s.imu_t_ns[keep], "imu_quat_wxyz": s.imu_quat_wxyz[keep],
                         "imu_gyro": s.imu_gyro[keep], "imu_acc": s.imu_acc[keep]})  # fmt: skip


@pytest.mark.parametrize("max_gap", [10, 40])
def test_import_records_gap_and_never_interpolates_across(tmp_path: Path, make_streams, max_gap: int) -> None:
    s = make_streams(extras=False)
    log = write_log(tmp_path / "gap.db3", _drop_imu(s, 40, 60))  # 20 IMU samples missing
    run = import_log(log, get_preset("ros2-standard"), max_gap=max_gap)
    gyro = run.array("imu_gyro")
    if max_gap == 10:
        assert [(g.topic, g.missing_samples) for g in run.meta.gaps] == [("/imu", 20)]
        assert np.isnan(gyro[40:60]).all() and not np.isnan(gyro[:40]).any() and not np.isnan(gyro[60:]).any()
        assert run.meta.nonfinite["imu_gyro_x"] == 20
        back = read_run(write_run(run, tmp_path / "gap.parquet"))  # flagged NaN passes validation
        assert back.meta.gaps == run.meta.gaps
    else:
        assert run.meta.gaps == [] and not np.isnan(gyro).any()
    imu_stats = next(t for t in run.meta.topic_stats if t.topic == "/imu")
    assert imu_stats.dropped == 20 and imu_stats.count == len(s.imu_t_ns) - 20


def test_duplicate_and_out_of_order_clock_samples_are_counted(tmp_path: Path, make_streams) -> None:
    s = make_streams(extras=False)
    order = np.arange(len(s.joint_t_ns))
    order[[10, 11]] = order[[11, 10]]  # one swapped pair
    order = np.insert(order, 20, 19)  # one repeated row
    bad = LogStreams(**{**s.__dict__, "joint_t_ns": s.joint_t_ns[order], "q": s.q[order], "dq": s.dq[order],
                        "tau_meas": s.tau_meas[order]})  # fmt: skip
    run = import_log(write_log(tmp_path / "bad.csv", bad), get_preset("ros2-standard"))
    stats = run.meta.topic_stats[0]
    assert (stats.count, stats.duplicates, stats.out_of_order) == (len(order), 1, 1)
    np.testing.assert_array_equal(run.t_ns, s.joint_t_ns)  # sorted, the duplicate dropped: and said so above
    np.testing.assert_array_equal(run.array("q"), s.q)
