"""Library errors say what is wrong in the library's terms; only the CLI names the option that changes it."""

from __future__ import annotations

import ast
import functools
import re
from pathlib import Path

import pytest

import rina_logs as rl
from rina_logs.cli import main
from rina_logs.commands import PARAMETER_OPTIONS, error_line
from rina_logs.errors import ConfigError

ROOT = Path(__file__).resolve().parents[2]
LIBRARY = ("rina_logs", "importers", "replay")
FLAG = re.compile(r"(?<![\w-])--[a-z][a-z-]*")
# library arguments no CLI option sets (the twin's writer takes the format from --out's suffix, checked before)
API_ONLY = {"fmt"}


@functools.cache
def _library_trees() -> tuple[tuple[Path, ast.Module], ...]:
    files = [f for root in LIBRARY for f in sorted((ROOT / root).rglob("*.py"))]
    return tuple((f, ast.parse(f.read_text())) for f in files if "commands" not in f.parts and f.name != "cli.py")


def _error_calls(tree: ast.AST) -> list[ast.AST]:
    """Return every raised expression and every call of an error class (``...Error(...)``, ``OutputExists(...)``)."""
    out: list[ast.AST] = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Raise) and node.exc is not None:
            out.append(node.exc)
        elif isinstance(node, ast.Call):
            name = node.func.attr if isinstance(node.func, ast.Attribute) else getattr(node.func, "id", "")
            if name.endswith(("Error", "Exists", "Missing")):
                out.append(node)
    return out


def test_no_library_error_message_names_a_cli_option() -> None:
    found = []
    for f, tree in _library_trees():
        for call in _error_calls(tree):
            for sub in ast.walk(call):
                if isinstance(sub, ast.Constant) and isinstance(sub.value, str) and FLAG.search(sub.value):
                    found.append(f"{f.relative_to(ROOT)}:{sub.lineno}: {sub.value!r}")
    assert found == []


def test_every_parameter_an_error_names_has_a_cli_option() -> None:
    named = set()
    for _, tree in _library_trees():
        for node in ast.walk(tree):
            if isinstance(node, ast.keyword) and node.arg == "parameter" and isinstance(node.value, ast.Constant):
                named.add(node.value.value)
    assert "adapt_s" in named and "names" in named  # the scan sees them
    assert named - API_ONLY <= set(PARAMETER_OPTIONS), named - API_ONLY - set(PARAMETER_OPTIONS)
    assert all(FLAG.search(option) for option in PARAMETER_OPTIONS.values())


def test_the_cli_adds_the_option_and_the_library_does_not(
    run_file: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "x.rrd"
    with pytest.raises(ConfigError) as err:
        rl.view(run_file, out, names=["a", "b"])
    assert str(err.value) == "got 2 name(s) for 1 Run(s): one name per Run" and err.value.parameter == "names"
    assert main(["view", str(run_file), "--save", str(out), "--name", "a", "--name", "b"]) == 2
    assert capsys.readouterr().err == "error: got 2 name(s) for 1 Run(s): one name per Run (--name, once per Run)\n"
    assert not out.exists()


def test_error_line_maps_a_parameter_and_leaves_other_errors_alone() -> None:
    assert error_line(ConfigError("too short", parameter="adapt_s")) == "too short (--adapt-s)"
    assert error_line(ConfigError("too short", parameter="no_such_argument")) == "too short"
    assert error_line(ConfigError("bad", path="x.csv")) == "x.csv: bad"
    assert error_line(ValueError("plain")) == "plain"
