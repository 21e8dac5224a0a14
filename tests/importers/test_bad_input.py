"""Bad input through the CLI: exit code 2, one line naming the file and the problem, never a traceback."""

from __future__ import annotations

import re
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from rina_logs.cli import main
from rina_logs.replay.twin.writers import LogStreams, write_log


def run_cli(capsys: pytest.CaptureFixture[str], *argv: str) -> tuple[int, str, str]:
    """Return (exit code, stdout, stderr) of one CLI call."""
    code = main(list(argv))
    out = capsys.readouterr()
    return code, out.out, out.err


def one_error_line(err: str, path: Path, pattern: str) -> None:
    """Assert that stderr is exactly one 'error: <path>: …' line matching ``pattern``."""
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert lines[0].startswith(f"error: {path}"), lines[0]
    assert "Traceback" not in err
    import re

    assert re.search(pattern, lines[0]), lines[0]


@pytest.fixture
def good_logs(tmp_path: Path, make_streams) -> dict[str, Path]:
    s = make_streams(extras=False)
    src = tmp_path / "src"
    return {fmt: write_log(src / f"good.{fmt}", s) for fmt in ("bag", "mcap", "db3", "csv")}


@pytest.mark.parametrize("suffix", [".bag", ".mcap", ".db3", ".csv"])
def test_zero_byte_file(tmp_path: Path, capsys, suffix: str) -> None:
    path = tmp_path / f"empty{suffix}"
    path.write_bytes(b"")
    code, _, err = run_cli(capsys, "import", str(path), "--out", str(tmp_path / "out"))
    assert code == 2
    one_error_line(err, path, r"file is empty \(0 bytes\)")
    code, _, err = run_cli(capsys, "inspect", str(path))
    assert code == 2
    one_error_line(err, path, r"file is empty")


@pytest.mark.parametrize("fmt", ["bag", "mcap", "db3"])
def test_truncated_file(tmp_path: Path, capsys, make_streams, fmt: str) -> None:
    """Cut at half: the valid start imports, with one warning naming the damage; cut to a stub: an error.

    3 s, not 0.4 s: an MCAP chunk is one zstd frame of 128 KiB blocks, and a cut keeps only whole blocks.
    """
    data = write_log(tmp_path / f"src.{fmt}", make_streams(seconds=3.0, extras=False)).read_bytes()
    path = tmp_path / f"cut.{fmt}"
    path.write_bytes(data[: len(data) // 2])
    code, out, err = run_cli(capsys, "import", str(path), "--out", str(tmp_path / "out"))
    assert code == 0, err
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith(f"warning: {path}: damaged file: damage at byte "), err
    assert re.search(r"recovered \d+ messages before it", lines[0]), lines[0]
    samples = int(re.search(r": (\d+) samples", out).group(1))  # type: ignore[union-attr]
    assert 0.3 * 750 <= samples < 750  # the 3 s log has 750 clock samples
    stub = tmp_path / f"stub.{fmt}"
    stub.write_bytes(data[:40])
    code, _, err = run_cli(capsys, "import", str(stub), "--out", str(tmp_path / "out"))
    assert code == 2
    one_error_line(err, stub, r"cannot (open|read|decode)")


def test_truncated_csv_row(tmp_path: Path, capsys, good_logs: dict[str, Path]) -> None:
    text = good_logs["csv"].read_text()
    path = tmp_path / "cut.csv"
    path.write_text(text[: len(text) // 2 + 7])  # ends inside a row
    code, _, err = run_cli(capsys, "import", str(path), "--out", str(tmp_path / "out"))
    assert code == 2
    one_error_line(err, path, r"last row has \d+ fields, the header 65: the file is truncated")


@pytest.mark.parametrize(("fmt", "where"), [("mcap", 0.5), ("bag", 13 / 1e9), ("db3", 16 / 1e9), ("csv", 0.5)])
def test_one_byte_flipped(tmp_path: Path, capsys, make_streams, fmt: str, where: float) -> None:
    """A flip in CRC-protected chunks (MCAP), in a record header (bag), the sqlite header or CSV text is caught."""
    src = write_log(tmp_path / f"src.{fmt}", make_streams(extras=False))
    data = bytearray(src.read_bytes())
    i = max(int(len(data) * where), int(where * 1e9) if where < 1e-6 else 0)
    data[i] ^= 0xFF
    path = tmp_path / f"flipped.{fmt}"
    path.write_bytes(bytes(data))
    code, _, err = run_cli(capsys, "import", str(path), "--out", str(tmp_path / "out"))
    assert code == 2
    one_error_line(err, path, r"cannot (open|read|decode|parse)")


def test_bz2_chunk_flip_is_caught(tmp_path: Path, capsys, make_streams) -> None:
    src = write_log(tmp_path / "src.bag", make_streams(extras=False), fmt="bag-bz2")
    data = bytearray(src.read_bytes())
    data[len(data) // 2] ^= 0xFF  # inside a bz2 chunk: its CRC fails
    path = tmp_path / "flipped.bag"
    path.write_bytes(bytes(data))
    code, _, err = run_cli(capsys, "import", str(path), "--out", str(tmp_path / "out"))
    assert code == 2
    one_error_line(err, path, r"cannot (open|read|decode)")


def test_wrong_extension(tmp_path: Path, capsys, good_logs: dict[str, Path]) -> None:
    renamed = tmp_path / "really_csv.bag"
    shutil.copy(good_logs["csv"], renamed)
    code, _, err = run_cli(capsys, "import", str(renamed), "--out", str(tmp_path / "out"))
    assert code == 2
    one_error_line(err, renamed, r"does not start like a \.bag file")
    odd = tmp_path / "log.txt"
    shutil.copy(good_logs["bag"], odd)
    code, _, err = run_cli(capsys, "inspect", str(odd))
    assert code == 2
    one_error_line(err, odd, r"unsupported extension '\.txt'")


def test_folder_without_metadata(tmp_path: Path, capsys, make_streams) -> None:
    bag = write_log(tmp_path / "mybag", make_streams(extras=False), fmt="ros2-sqlite3")
    (bag / "mybag.db3").rename(bag / "mybag_0.db3")
    (bag / "metadata.yaml").unlink()
    code, _, err = run_cli(capsys, "import", str(bag), "--out", str(tmp_path / "out"))
    assert code == 2
    one_error_line(err, bag, r"ROS 2 storage files \(mybag_0\.db3\) but no metadata\.yaml")
    code, _, err = run_cli(capsys, "inspect", str(bag))
    assert code == 2
    one_error_line(err, bag, r"no metadata\.yaml")
    empty = tmp_path / "nothing"
    empty.mkdir()
    code, _, err = run_cli(capsys, "import", str(empty), "--out", str(tmp_path / "out"))
    assert code == 2
    one_error_line(err, empty, r"folder holds no logs")


def test_topic_with_no_messages(tmp_path: Path, capsys, make_streams) -> None:
    s = make_streams(extras=False)
    no_imu = LogStreams(**{**s.__dict__, "imu_t_ns": s.imu_t_ns[:0], "imu_quat_wxyz": s.imu_quat_wxyz[:0],
                           "imu_gyro": s.imu_gyro[:0], "imu_acc": s.imu_acc[:0]})  # fmt: skip
    path = write_log(tmp_path / "noimu.mcap", no_imu)
    code, _, err = run_cli(capsys, "import", str(path), "--out", str(tmp_path / "out"))
    assert code == 2
    one_error_line(err, path, r"topic '/imu' \(sensor_msgs/msg/Imu\) has no messages")


def test_missing_topic_lists_what_the_log_has(tmp_path: Path, capsys, good_logs: dict[str, Path]) -> None:
    path = good_logs["db3"]
    code, _, err = run_cli(capsys, "import", str(path), "--preset", "unitree-sdk", "--out", str(tmp_path / "out"))
    assert code == 2
    one_error_line(err, path, r"log has no topic '/low_state' .*the log has: .*/joint_states \(sensor_msgs/msg/Joint")


def test_some_bad_some_good_exit_1_and_outputs(tmp_path: Path, capsys, good_logs: dict[str, Path]) -> None:
    folder = tmp_path / "batch"
    folder.mkdir()
    for p in good_logs.values():
        shutil.copy(p, folder / p.name)
    (folder / "broken.mcap").write_bytes(b"\x89MCAP0\r\n garbage")
    out = tmp_path / "out"
    code, stdout, err = run_cli(capsys, "import", str(folder), "--out", str(out))
    assert code == 1
    one_error_line(err, folder / "broken.mcap", r"cannot")
    # four logs share the stem "good": each gets its own name
    assert sorted(p.name for p in out.iterdir() if p.name != ".tasks") == [  # .tasks: resume records
        "good_bag.parquet", "good_csv.parquet", "good_db3.parquet", "good_mcap.parquet"]  # fmt: skip
    assert stdout.count("samples") == 4
    # a second run skips the current output; one it has no record of making is refused, --force replaces
    code, _, err = run_cli(capsys, "import", str(good_logs["bag"]), "--out", str(out / "again"))
    assert code == 0
    code, _, err = run_cli(capsys, "import", str(good_logs["bag"]), "--out", str(out / "again"))
    assert code == 0 and "skipped 1 of 1" in err
    shutil.rmtree(out / "again" / ".tasks")
    code, _, err = run_cli(capsys, "import", str(good_logs["bag"]), "--out", str(out / "again"))
    assert code == 2 and "output exists; pass --force to replace it" in err
    code, _, err = run_cli(capsys, "import", str(good_logs["bag"]), "--out", str(out / "again"), "--force")
    assert code == 0


def test_inspect_run_lists_columns_stages_payload(tmp_path: Path, capsys, make_streams) -> None:
    log = write_log(tmp_path / "x.mcap", make_streams())
    assert run_cli(capsys, "import", str(log), "--out", str(tmp_path))[0] == 0
    code, out, _ = run_cli(capsys, "inspect", str(tmp_path / "x.parquet"))
    assert code == 0
    assert "tau_cmd             12" in out and "gt_contact           4" in out
    assert "payload: 5lb-F (2.27 kg at [0.0762, 0.0, 0.05]); terrain: grass" in out
    assert "import (v" in out and '"topic_map": "ros2-standard"' in out
    code, out, _ = run_cli(capsys, "inspect", str(log))
    assert code == 0
    assert "/joint_states" in out and "100 msgs" in out and "250.00 Hz" in out


def test_subprocess_bad_input_has_no_traceback(tmp_path: Path) -> None:
    path = tmp_path / "zero.bag"
    path.write_bytes(b"")
    proc = subprocess.run([sys.executable, "-m", "rina_logs", "import", str(path), "--out", str(tmp_path / "o")],
                          capture_output=True, text=True, timeout=120)  # fmt: skip
    assert proc.returncode == 2
    assert proc.stderr.strip() == f"error: {path}: file is empty (0 bytes)"
    np.testing.assert_equal(list((tmp_path).iterdir()), [path])  # nothing written
