"""Damaged recordings keep their valid part (issue 13.4): a log cut at 50 % imports its start with a warning.

Acceptance: a 60 s log (500 Hz, contacts and ground-truth odometry, as the twin writes it, through the
twin's own writers) as bare MCAP, bare db3 and ROS 1 bag, cut at 50 %, each imports with at least 45 %
of the clock samples, a note naming where the damage starts, the damage in the Run's import stage, and
every sample equal to the clean import's at the same stamp.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from rina_logs.importers.pipeline import import_to_file, summarize_log
from rina_logs.importers.presets import get_preset
from rina_logs.replay.twin.writers import write_log
from rina_logs.run import read_run

ROS2 = get_preset("ros2-standard")


def _cut_and_import(tmp_path: Path, log: Path, share: float) -> tuple[float, object, object]:
    """Return (clock share recovered, recovered Run, clean Run) for ``log`` cut at ``share`` of its bytes."""
    clean = read_run(import_to_file(log, ROS2, tmp_path / f"clean_{log.suffix[1:]}.parquet").path)
    cut = tmp_path / f"cut{log.suffix}"
    data = log.read_bytes()
    cut.write_bytes(data[: int(len(data) * share)])
    notes = summarize_log(cut).notes
    assert any(n.startswith("damaged file: damage at byte ") for n in notes), notes  # what inspect shows
    done = import_to_file(cut, ROS2, tmp_path / f"cut_{log.suffix[1:]}.parquet")
    run = read_run(done.path)
    assert any(n.startswith("damaged file: damage at byte ") and "messages before it" in n for n in run.meta.notes)
    damaged = run.meta.stages[0].params["damaged_source"]
    assert isinstance(damaged, dict) and int(damaged["messages_recovered"]) > 0  # type: ignore[arg-type]
    idx = np.searchsorted(clean.table["t_ns"].to_numpy(), run.table["t_ns"].to_numpy())
    np.testing.assert_array_equal(clean.table["t_ns"].to_numpy()[idx], run.table["t_ns"].to_numpy())
    for col in ("q_FR_hip", "dq_RL_calf", "tau_meas_FL_thigh"):
        np.testing.assert_array_equal(clean.table[col].to_numpy()[idx], run.table[col].to_numpy())
    return len(run) / len(clean), run, clean


@pytest.mark.parametrize("fmt", ["mcap", "db3", "bag"])
def test_cut_log_keeps_its_start(tmp_path: Path, make_streams, fmt: str) -> None:
    log = write_log(tmp_path / f"log.{fmt}", make_streams(seconds=3.0))
    share, _, _ = _cut_and_import(tmp_path, log, 0.5)
    assert 0.3 <= share < 1.0


@pytest.mark.slow
@pytest.mark.parametrize("fmt", ["mcap", "db3", "bag"])
def test_60s_log_cut_at_half_keeps_45_percent(tmp_path: Path, make_streams, fmt: str) -> None:
    log = write_log(tmp_path / f"log.{fmt}", make_streams(seconds=60.0, rate_hz=500.0))
    share, run, clean = _cut_and_import(tmp_path, log, 0.5)
    print(f"{fmt}: {len(run)} of {len(clean)} clock samples recovered ({100 * share:.1f} %)")  # type: ignore[arg-type]
    assert share >= 0.45
