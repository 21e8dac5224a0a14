"""benchmarks/compensation_variants.py: its summary over trials and its refusal of a contact change off concrete."""

from __future__ import annotations

import sys
from types import ModuleType

import pytest

from tests.fixtures.scripts import load_script


def _bench() -> ModuleType:
    return load_script("benchmarks/compensation_variants.py")


def test_summary_means_falls_and_gain_over_the_first_variant() -> None:
    rows = [
        {"variant": "wbic", "lin3": 0.10, "ang3": 0.30, "fell_at": None},
        {"variant": "rina", "lin3": 0.07, "ang3": 0.27, "fell_at": None},
        {"variant": "wbic", "lin3": 0.14, "ang3": 0.34, "fell_at": None},
        {"variant": "rina", "lin3": 0.11, "ang3": 0.29, "fell_at": 4.2},
    ]
    s = _bench().summary(rows)
    assert list(s) == ["wbic", "rina"]
    assert s["wbic"]["lin3"] == pytest.approx(0.12) and s["wbic"]["gain_lin3"] == pytest.approx(0.0)
    assert s["rina"]["gain_lin3"] == pytest.approx(1 - 0.09 / 0.12)
    assert s["rina"]["gain_ang3"] == pytest.approx(1 - 0.28 / 0.32)
    assert (s["rina"]["trials"], s["rina"]["falls"], s["wbic"]["falls"]) == (2, 1, 0)


def test_contact_change_is_refused_off_concrete_before_anything_runs(capsys: pytest.CaptureFixture[str]) -> None:
    before = list(sys.path)  # the benchmark puts its own folder on sys.path to import twin_calibration
    try:
        with pytest.raises(SystemExit) as err:
            _bench().main(["--terrain", "grass", "--contact", "0.02,0.35", "wbic=none"])
        assert err.value.code == 2
        assert "--contact changes concrete only, not --terrain 'grass'" in capsys.readouterr().err
        with pytest.raises(SystemExit) as err:
            _bench().main(["--contact", "0.02", "wbic=none"])
        assert err.value.code == 2
        assert "--contact: expected TIMECONST,DAMPRATIO" in capsys.readouterr().err
    finally:
        sys.path[:] = before
