"""CLI start-up and error discipline: light imports for --help, one line per error, quiet closed pipes, Ctrl-C."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from collections.abc import Callable
from pathlib import Path

import pytest

from rina_logs.cli import main
from rina_logs.commands import inspect_cmd

EXE = str(Path(sys.executable).with_name("rina-logs"))
HEAVY = ("torch", "mujoco", "rerun", "scipy.signal")
PROBE = """
import sys
from rina_logs.cli import main
try:
    code = main(sys.argv[1:])
except SystemExit as exit_:
    code = exit_.code
sys.stdout.flush()
print("LOADED", " ".join(m for m in {heavy!r} if m in sys.modules), file=sys.stderr)
"""


def _loaded(*args: str) -> list[str]:
    probe = subprocess.run([sys.executable, "-c", PROBE.format(heavy=HEAVY), *args], capture_output=True,
                           text=True, timeout=300, check=False)  # fmt: skip
    line = [ln for ln in probe.stderr.splitlines() if ln.startswith("LOADED")]
    assert line, probe.stderr
    return line[-1].split()[1:]


@pytest.mark.parametrize("args", [["--help"], ["inspect", "--help"], ["import", "--help"], ["view", "--help"],
                                  ["twin", "--help"], ["twin", "run", "--help"]], ids=" ".join)  # fmt: skip
def test_help_loads_no_heavy_module(args: list[str]) -> None:
    assert _loaded(*args) == []


def test_inspect_of_a_raw_log_loads_no_heavy_module(raw_log: Path) -> None:
    assert _loaded("inspect", str(raw_log)) == []


def test_top_level_help_lists_every_command_without_importing_them(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as info:
        main(["--help"])
    assert info.value.code == 0
    text = capsys.readouterr().out
    for name in ("import", "inspect", "estimate", "train", "compare", "diagnose", "view", "demo", "twin"):
        assert f"    {name} " in text


def test_an_unexpected_exception_is_one_internal_error_line(
    monkeypatch: pytest.MonkeyPatch, raw_log: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    # a bug cannot be provoked through real input (that would be a bug to fix): the command itself is replaced
    def broken(args: object) -> int:
        return {}["missing"]  # type: ignore[no-any-return]

    monkeypatch.setattr(inspect_cmd, "run", broken)
    assert main(["inspect", str(raw_log)]) == 3
    err = capsys.readouterr().err
    assert err == "internal error: KeyError: 'missing' (rerun with --debug for the traceback)\n"
    assert main(["--debug", "inspect", str(raw_log)]) == 3
    err = capsys.readouterr().err
    assert err.startswith("Traceback (most recent call last):") and "KeyError: 'missing'" in err
    assert err.splitlines()[-1].startswith("internal error: KeyError")


def test_ctrl_c_inside_a_compiled_kernel_is_an_interrupt_not_an_internal_error(
    monkeypatch: pytest.MonkeyPatch, raw_log: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    # what numba's dispatcher raises when SIGINT lands during its call (seen in test_ctrl_c_while_a_command_runs):
    # "SystemError: CPUDispatcher(<function leg_tasks_kernel ...>) returned a result with an exception set"
    def interrupted_in_a_kernel(args: object) -> int:
        try:
            raise KeyboardInterrupt
        except KeyboardInterrupt as err:
            raise SystemError("CPUDispatcher(<function k>) returned a result with an exception set") from err

    monkeypatch.setattr(inspect_cmd, "run", interrupted_in_a_kernel)
    assert main(["inspect", str(raw_log)]) == 130
    assert capsys.readouterr().err == "error: interrupted\n"

    def a_bug_while_handling_another(args: object) -> int:
        try:
            raise ValueError("first")
        except ValueError:
            return {}["missing"]  # type: ignore[no-any-return]

    monkeypatch.setattr(inspect_cmd, "run", a_bug_while_handling_another)
    assert main(["inspect", str(raw_log)]) == 3  # only an interrupt behind it makes an interrupt


def test_an_os_error_names_the_file(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    folder = tmp_path / "not_a_run.parquet"
    folder.mkdir()
    code = main(["inspect", str(folder)])
    err = capsys.readouterr().err
    assert code == 2
    assert err.count("\n") == 1 and err.startswith("error: ") and str(folder) in err, err


def test_a_closed_stdout_exits_quietly() -> None:
    # argparse itself swallows a failed write of --help (exit 0); a command's output ends with 141 (128 + SIGPIPE)
    for args, code in ((["twin", "list"], 141), (["--help"], 0), (["inspect", "--help"], 0)):
        proc = subprocess.Popen([EXE, *args], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        assert proc.stdout is not None
        proc.stdout.close()  # the reader is gone before the first write: every write gets EPIPE
        _, err = proc.communicate(timeout=300)
        assert err == "", err
        assert proc.returncode == code


def test_head_of_a_listing_prints_no_error() -> None:
    out = subprocess.run(f"'{EXE}' twin list | head -1", shell=True, capture_output=True, text=True, timeout=300,
                         check=False)  # fmt: skip
    assert out.stdout == "scenarios:\n"
    assert out.stderr == ""


def _interrupt(args: list[str], after_line: str, delay_s: float) -> tuple[int, list[str]]:
    """Start ``rina-logs ARGS`` with import timing on, send SIGINT ``delay_s`` after module ``after_line`` loads.

    (Import timing reports import statements only, not ``importlib.import_module``.)
    """
    env = {**os.environ, "PYTHONPROFILEIMPORTTIME": "1"}
    proc = subprocess.Popen([EXE, *args], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env)
    assert proc.stderr is not None
    lines: list[str] = []
    for line in proc.stderr:
        lines.append(line.rstrip("\n"))
        if line.rsplit("|", 1)[-1].strip() == after_line:
            break
    else:
        pytest.fail(f"the process ended before importing {after_line}: {lines[-5:]}")
    time.sleep(delay_s)
    proc.send_signal(signal.SIGINT)
    _, rest = proc.communicate(timeout=120)
    return proc.returncode, lines + rest.splitlines()


def test_ctrl_c_during_start_up_imports(tmp_path: Path) -> None:
    out = tmp_path / "sim.mcap"
    code, lines = _interrupt(["twin", "run", "--scenario", "mount", "--duration", "30", "--out", str(out)],
                             "rina_logs.cli", 0.0)  # fmt: skip
    assert not any("Traceback" in ln or "KeyboardInterrupt" in ln for ln in lines), lines[-20:]
    assert lines[-1] == "error: interrupted"
    assert code == 130
    assert not out.exists()


def test_ctrl_c_while_a_command_runs(tmp_path: Path) -> None:
    out = tmp_path / "sim.mcap"
    code, lines = _interrupt(["twin", "run", "--scenario", "mount", "--duration", "60", "--no-progress", "--out",
                              str(out)], "mujoco", 3.0)  # fmt: skip
    assert not any("Traceback" in ln or "KeyboardInterrupt" in ln for ln in lines), lines[-20:]
    assert lines[-1] == "error: interrupted"
    assert code == 130
    assert not out.exists()


def test_unknown_command_is_a_usage_error(cli: Callable[..., subprocess.CompletedProcess[str]]) -> None:
    done = cli("frobnicate")
    assert done.returncode == 2
    assert "invalid choice: 'frobnicate'" in done.stderr and "Traceback" not in done.stderr
