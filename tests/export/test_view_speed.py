"""The export speed target (slow: run by `make test-slow`): 60 s at 500 Hz exports in under 5 s."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

BENCHMARK = Path(__file__).resolve().parents[2] / "benchmarks" / "view_speed.py"


@pytest.mark.slow
def test_sixty_seconds_at_500_hz_exports_in_under_five_seconds() -> None:
    env = dict(os.environ, RERUN_ANALYTICS="0")
    done = subprocess.run([sys.executable, str(BENCHMARK), "--repeat", "1"], capture_output=True, text=True,
                          env=env, timeout=300, check=True)  # fmt: skip
    result = json.loads(done.stdout)
    assert result["samples"] == 30000 and result["columns"] > 250
    assert result["export_s"] < 5.0, result
