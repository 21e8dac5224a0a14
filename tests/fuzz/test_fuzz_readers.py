"""Fuzz acceptance (issue 13): seeded mutants of clean logs, Runs and topic maps over every reader.

Each mutant is read in a memory-limited worker under a time limit (benchmarks/fuzz_readers.py, which
also prints the counts as JSON). Asserted: 0 tracebacks, 0 hangs, 0 wrong results (a Run read without
a note that differs from the clean import in a checksummed format, or a recovered Run that disagrees
with the clean one on its samples). The default tier runs 2 mutants per input kind; the slow tier 1000.
"""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path
from types import ModuleType
from typing import Any

import pytest

SCRIPT = Path(__file__).resolve().parents[2] / "benchmarks" / "fuzz_readers.py"


def _fuzz() -> ModuleType:
    spec = importlib.util.spec_from_file_location("fuzz_readers", SCRIPT)
    assert spec is not None and spec.loader is not None
    mod = importlib.util.module_from_spec(spec)
    sys.modules["fuzz_readers"] = mod
    spec.loader.exec_module(mod)
    return mod


def _check(result: dict[str, Any], mutants: int) -> None:
    assert result["mutants"] == mutants
    counted = sum(result[k] for k in ("ok", "recovered", "clean_errors", "tracebacks", "hangs", "wrong",
                                      "unprotected_changed"))  # fmt: skip
    assert counted == mutants
    assert result["tracebacks"] == 0, result["examples"]["tracebacks"]
    assert result["hangs"] == 0, result["examples"]["hangs"]
    assert result["wrong"] == 0, result["examples"]["wrong"]
    assert result["clean_errors"] > 0  # the mutants do break files: the campaign is not vacuous


@pytest.mark.timeout(600)
def test_fuzz_small() -> None:
    result = _fuzz().campaign(mutants=18, seed=1, timeout=60.0, mem_mb=4096, seconds=0.4)
    _check(result, 18)


@pytest.mark.slow
@pytest.mark.timeout(7200)
def test_fuzz_1000() -> None:
    result = _fuzz().campaign(mutants=1000, seed=0, timeout=60.0, mem_mb=4096, seconds=0.5)
    _check(result, 1000)
    assert result["recovered"] > 0
