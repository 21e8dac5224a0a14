"""The streamed import (what ``rina-logs import`` runs): the same file as the whole-log Run, bounded reads.

``import_to_file`` spills extracted values to disk and aligns and writes a few clock samples at a time;
with a tiny window every topic's interpolation, hold, slerp, gap and out-of-order handling crosses
many window boundaries, and the file must still equal ``write_run(import_log(...))`` bit for bit.
"""

from __future__ import annotations

import json
import sqlite3
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import pytest

from rina_logs.cli import main
from rina_logs.errors import CorruptLog, OutputExists, SchemaError
from rina_logs.importers.base import SpilledGroup
from rina_logs.importers.pipeline import import_log, import_to_file
from rina_logs.importers.presets import get_preset
from rina_logs.replay.twin.writers import LogStreams, write_log
from rina_logs.robots.model import load_robot
from rina_logs.run import RunMeta, RunWriter, read_run, write_run

WINDOW = 7  # clock samples per window: prime, so cuts fall everywhere relative to the 10-sample /cmd_vel period


def assert_same_file(streamed: Path, whole: Path) -> None:
    """Assert equal columns bit for bit (NaN included) and equal metadata (but the stage's clock time)."""
    a, b = pq.read_table(streamed), pq.read_table(whole)
    assert a.schema.names == b.schema.names and a.schema.types == b.schema.types
    for name in a.schema.names:
        x, y = a[name].to_numpy(), b[name].to_numpy()
        np.testing.assert_array_equal(x.view(np.int64), y.view(np.int64), err_msg=name)
    ka, kb = a.schema.metadata, b.schema.metadata
    assert set(ka) == set(kb) == {b"pandas", b"rina_logs"} and ka[b"pandas"] == kb[b"pandas"]
    ma, mb = json.loads(ka[b"rina_logs"]), json.loads(kb[b"rina_logs"])
    for m in (ma, mb):
        for stage in m["stages"]:
            stage.pop("created_utc")
    assert ma == mb
    assert set(pq.ParquetFile(streamed).metadata.metadata) == set(pq.ParquetFile(whole).metadata.metadata)


def rich_streams(s: LogStreams) -> LogStreams:
    """Return streams at several rates: IMU at half rate with a gap, odometry offset, contacts stopping early."""
    imu = np.r_[0:20, 36 : len(s.imu_t_ns)][::2]  # half rate, and a 16-sample hole (8 IMU periods > max_gap 5)
    odom_t = s.odom_t_ns + 1_300_000  # 1.3 ms after every joint stamp: interpolated (linear and slerp) everywhere
    n_contacts = len(s.contacts_t_ns) - 20  # stops 20 samples early: NaN beyond one period past its end
    return LogStreams(**{**s.__dict__, "imu_t_ns": s.imu_t_ns[imu], "imu_quat_wxyz": s.imu_quat_wxyz[imu],
                         "imu_gyro": s.imu_gyro[imu], "imu_acc": s.imu_acc[imu], "odom_t_ns": odom_t,
                         "cmd_t_ns": s.cmd_t_ns + 3_000_000, "contacts_t_ns": s.contacts_t_ns[:n_contacts],
                         "foot_forces": s.foot_forces[:n_contacts]})  # fmt: skip


def both(log: Path, tmp_path: Path, preset: str = "ros2-standard", max_gap: int = 5) -> tuple[Path, Path]:
    """Return (streamed file, whole-log file) of one log."""
    tmap = get_preset(preset)
    whole = write_run(import_log(log, tmap, max_gap=max_gap), tmp_path / "whole" / "run.parquet")
    done = import_to_file(log, tmap, tmp_path / "streamed" / "run.parquet", max_gap=max_gap, window=WINDOW)
    assert pq.ParquetFile(done.path).metadata.num_row_groups == -(-done.samples // WINDOW)
    return done.path, whole


def disordered_rows(s: LogStreams) -> LogStreams:
    """Return the streams with joint row 10 arriving 30 rows late and row 60 twice (CSV rows keep their order)."""
    order = np.r_[0:10, 11:41, 10, 41:61, 60, 61 : len(s.joint_t_ns)]
    return LogStreams(**{**s.__dict__, "joint_t_ns": s.joint_t_ns[order], "q": s.q[order], "dq": s.dq[order],
                         "tau_meas": s.tau_meas[order]})  # fmt: skip


FORMATS = [("log.db3", None), ("log.bag", None), ("log.mcap", None), ("bag_mcap", "ros2-mcap"), ("log.csv", None),
           ("late.csv", None)]  # fmt: skip


@pytest.mark.parametrize(("name", "fmt"), FORMATS)
def test_streamed_equals_whole_log(tmp_path: Path, make_streams, name: str, fmt: str | None) -> None:
    streams = rich_streams(make_streams())
    log = write_log(tmp_path / name, disordered_rows(streams) if name == "late.csv" else streams, fmt=fmt)
    streamed, whole = both(log, tmp_path)
    assert_same_file(streamed, whole)
    run = read_run(streamed)
    if name == "late.csv":
        stats = run.meta.topic_stats[0]
        assert (stats.count, stats.out_of_order, stats.duplicates) == (101, 1, 1)
        np.testing.assert_array_equal(run.array("q"), streams.q)
    if not name.endswith(".csv"):  # the CSV holds its values on the joint clock already
        assert [(g.topic, g.missing_samples) for g in run.meta.gaps] == [("/imu", 8)]
        assert run.meta.nonfinite["imu_gyro_x"] > 0 and run.meta.nonfinite["foot_force_FR"] > 0
    assert run.meta.nonfinite.get("gt_contact_FR") == run.meta.nonfinite.get("foot_force_FR")


@pytest.mark.parametrize("ros1", [True, False], ids=["ros1-bag", "ros2-sqlite3"])
def test_streamed_equals_whole_log_unitree_sdk(tmp_path: Path, unitree_log, ros1: bool) -> None:
    log, *_ = unitree_log(tmp_path, ros1=ros1)
    streamed, whole = both(log, tmp_path, preset="unitree-sdk")
    assert_same_file(streamed, whole)
    assert read_run(streamed).has("tau_cmd")  # derived from the PD parts window by window


def _reorder_db3(path: Path) -> None:
    """Make /joint_states message 10 arrive 30 samples late (header stamp unchanged) and store message 60 twice."""
    with sqlite3.connect(path) as db:
        tid = db.execute("SELECT id FROM topics WHERE name = '/joint_states'").fetchone()[0]
        rows = db.execute("SELECT id, timestamp FROM messages WHERE topic_id = ? ORDER BY timestamp", (tid,)).fetchall()
        db.execute("UPDATE messages SET timestamp = ? WHERE id = ?", (rows[40][1] + 1, rows[10][0]))
        db.execute("INSERT INTO messages (topic_id, timestamp, data) SELECT topic_id, timestamp, data FROM messages "
                   "WHERE id = ?", (rows[60][0],))  # fmt: skip


def test_late_and_duplicated_messages_across_many_windows(tmp_path: Path, make_streams) -> None:
    """A message 30 samples late (4 windows) is sorted into place and counted, the same as the whole-log path."""
    s = make_streams()
    log = write_log(tmp_path / "late.db3", s)
    _reorder_db3(log)
    streamed, whole = both(log, tmp_path)
    assert_same_file(streamed, whole)
    run = read_run(streamed)
    stats = run.meta.topic_stats[0]
    assert (stats.topic, stats.count, stats.out_of_order, stats.duplicates) == ("/joint_states", 101, 1, 1)
    np.testing.assert_array_equal(run.t_ns, s.joint_t_ns)
    np.testing.assert_array_equal(run.array("q"), s.q)


def test_cli_import_streams_the_same_run(tmp_path: Path, make_streams, capsys) -> None:
    log = write_log(tmp_path / "log.mcap", rich_streams(make_streams()))
    assert main(["import", str(log), "--out", str(tmp_path / "cli"), "--max-gap", "5"]) == 0
    assert "100 samples, 0.396 s at 250.0 Hz, 1 gap(s), payload 5lb-F" in capsys.readouterr().out
    robot = load_robot().info()  # what the CLI records by default
    whole = write_run(import_log(log, get_preset("ros2-standard"), robot=robot, max_gap=5), tmp_path / "whole.parquet")
    assert_same_file(tmp_path / "cli" / "log.parquet", whole)
    left = sorted(p.name for p in (tmp_path / "cli").iterdir() if p.name != ".tasks")  # .tasks: resume records
    assert left == ["log.parquet"]  # no temp or spill left


def test_streamed_import_reads_one_window_at_a_time(tmp_path: Path, make_streams, monkeypatch) -> None:
    """Every value is read back from the spill files, never more rows at once than a window (plus two)."""
    reads: list[int] = []
    original = SpilledGroup._read

    def counting(self: SpilledGroup, fh, start: int, stop: int):  # type: ignore[no-untyped-def]
        reads.append(stop - start)
        return original(self, fh, start, stop)

    monkeypatch.setattr(SpilledGroup, "_read", counting)
    log = write_log(tmp_path / "log.db3", rich_streams(make_streams()))
    done = import_to_file(log, get_preset("ros2-standard"), tmp_path / "out" / "run.parquet", window=16)
    assert done.samples == 100 and reads and max(reads) <= 16 + 2
    assert sum(reads) >= 3 * 100  # the clock's q, dq and tau_meas alone: everything came from disk


def test_spilled_group_take_reads_runs_and_far_rows(tmp_path: Path) -> None:
    data = np.arange(3000, dtype=np.float64).reshape(1000, 3)
    path = tmp_path / "g.f64"
    data.tofile(path)
    group = SpilledGroup(path=path, n=1000, k=3)
    idx = np.r_[500:520, 3, 999, 521, 530, 0]  # a run, far-displaced rows, a short hop
    np.testing.assert_array_equal(group.take(idx), data[idx])
    np.testing.assert_array_equal(group.rows(990, 1000), data[990:])
    with pytest.raises(CorruptLog, match=r"spill file holds 3 values, not rows 999:1001 of 3"):
        group.rows(999, 1001)


def test_existing_output_refused_before_reading_and_nothing_left_behind(tmp_path: Path, make_streams) -> None:
    log = write_log(tmp_path / "log.db3", make_streams(extras=False))
    out = tmp_path / "out"
    target = out / "run.parquet"
    import_to_file(log, get_preset("ros2-standard"), target)
    before = target.read_bytes()
    with pytest.raises(OutputExists, match=r": output exists$"):  # the library names no CLI flag
        import_to_file(log, get_preset("ros2-standard"), target)
    assert target.read_bytes() == before
    cut = tmp_path / "cut.db3"
    cut.write_bytes(log.read_bytes()[:3000])  # not even one whole page: nothing to recover
    with pytest.raises(CorruptLog, match=r"cut\.db3"):
        import_to_file(cut, get_preset("ros2-standard"), out / "cut.parquet")
    assert sorted(p.name for p in out.iterdir()) == ["run.parquet"]  # no temp file, no spill folder
    with pytest.raises(OutputExists, match="refusing to overwrite an input"):
        import_to_file(log, get_preset("ros2-standard"), log, overwrite=True)


def test_run_writer_checks_time_across_blocks_and_empty_runs(tmp_path: Path) -> None:
    q = {f"q_{j}": np.zeros(3) for j in RunMeta().robot.joint_names}
    with pytest.raises(SchemaError, match=r"'t_ns': time goes backwards at row 3: 12 after 20"), \
            RunWriter(tmp_path / "bad.parquet", RunMeta()) as w:  # fmt: skip
        w.write(np.array([0, 10, 20]), q)
        w.write(np.array([12, 30, 40]), q)
    with pytest.raises(SchemaError, match=r"'t_ns': duplicate timestamp at row 3: 20 after 20"), \
            RunWriter(tmp_path / "dup.parquet", RunMeta()) as w:  # fmt: skip
        w.write(np.array([0, 10, 20]), q)
        w.write(np.array([20, 30, 40]), q)
    with pytest.raises(SchemaError, match=r"joint position column\(s\) \['q_FR_hip'\] missing"):
        RunWriter(tmp_path / "nojoint.parquet", RunMeta()).write(np.array([0]), {k: v[:1] for k, v in q.items()
                                                                                   if k != "q_FR_hip"})  # fmt: skip
    with pytest.raises(SchemaError, match="the Run has no samples"):
        RunWriter(tmp_path / "empty.parquet", RunMeta()).close()
    assert list(tmp_path.iterdir()) == []
