"""Nothing left behind (issue 13.6): an import killed with SIGKILL leaves the old Run or none, and the next
import into the same folder removes the dead one's spill folder and temp files."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from rina_logs.files import clean_stale_temps
from rina_logs.importers.pipeline import import_to_file
from rina_logs.importers.presets import get_preset
from rina_logs.replay.twin.writers import write_log
from rina_logs.run import read_run


def _leftovers(folder: Path) -> list[str]:
    # hidden entries, less the batch layer's resume records (.tasks/, complete files by design)
    return sorted(p.name for p in folder.iterdir() if p.name.startswith(".") and p.name != ".tasks")


def _kill_when(proc: subprocess.Popen[bytes], folder: Path, marker: str, timeout: float) -> bool:
    """SIGKILL ``proc`` as soon as an entry containing ``marker`` appears in ``folder``; return whether it did."""
    end = time.monotonic() + timeout
    while time.monotonic() < end and proc.poll() is None:
        if folder.is_dir() and any(marker in p.name for p in folder.iterdir()):
            proc.send_signal(signal.SIGKILL)
            proc.wait()
            return True
        time.sleep(0.002)
    proc.wait()
    return False


@pytest.mark.timeout(900)
def test_sigkill_during_import_leaves_old_output_and_next_import_cleans(tmp_path: Path, make_streams) -> None:
    log = write_log(tmp_path / "log.mcap", make_streams(seconds=3.0, extras=False))
    out = tmp_path / "out"
    target = out / "log.parquet"
    import_to_file(log, get_preset("ros2-standard"), target)
    before = target.read_bytes()
    cmd = [sys.executable, "-m", "rina_logs", "import", str(log), "--out", str(out), "--force"]
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                            env={**os.environ, "OMP_NUM_THREADS": "1"})  # fmt: skip
    assert _kill_when(proc, out, ".spill-", timeout=600), "the import finished before its spill folder was seen"
    assert proc.returncode == -signal.SIGKILL
    assert target.read_bytes() == before  # the old Run, untouched
    assert any(".spill-" in name for name in _leftovers(out))  # what SIGKILL leaves: the case to clean
    done = import_to_file(log, get_preset("ros2-standard"), target, overwrite=True)  # the next import, same folder
    assert _leftovers(out) == []  # the dead import's spill folder is gone, ours too
    assert done.samples == len(read_run(target)) == 750


def test_clean_stale_temps_keeps_live_and_unrelated_files(tmp_path: Path) -> None:
    target = tmp_path / "run.parquet"
    dead = subprocess.Popen([sys.executable, "-c", "pass"])
    dead.wait()
    stale_dir = tmp_path / f".run.parquet.spill-{dead.pid}-abc"
    stale_dir.mkdir()
    (stale_dir / "topic0").write_bytes(b"x")
    stale_tmp = tmp_path / f".run.parquet.{dead.pid}-xyz.tmp"
    stale_tmp.write_bytes(b"x")
    live = tmp_path / f".run.parquet.{os.getpid()}-live.tmp"
    live.write_bytes(b"x")
    other = tmp_path / f".other.parquet.{dead.pid}-xyz.tmp"
    other.write_bytes(b"x")
    recent_legacy = tmp_path / ".run.parquet.spill-q1w2e3"
    recent_legacy.mkdir()
    old_legacy = tmp_path / ".run.parquet.a1b2c3.tmp"
    old_legacy.write_bytes(b"x")
    os.utime(old_legacy, (time.time() - 7200, time.time() - 7200))
    removed = clean_stale_temps(target)
    assert sorted(p.name for p in removed) == sorted([stale_dir.name, stale_tmp.name, old_legacy.name])
    assert live.exists() and other.exists() and recent_legacy.exists()
