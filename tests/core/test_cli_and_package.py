"""The CLI shell and the package layout: every subcommand has --help, errors are one line, packages install."""

from __future__ import annotations

import re
import subprocess
import sys
import tomllib
from pathlib import Path

import pytest

from rina_logs.cli import build_parser, main
from rina_logs.commands import COMMAND_MODULES

ROOT = Path(__file__).resolve().parents[2]


def _subcommands() -> list[list[str]]:
    parser = build_parser()
    out: list[list[str]] = []
    for action in parser._subparsers._group_actions:  # type: ignore[union-attr]
        for name, sub in action.choices.items():
            out.append([name])
            for a in sub._actions:
                if a.__class__.__name__ == "_SubParsersAction":
                    out.extend([name, n] for n in a.choices)
    return out


def test_every_listed_command_module_exists() -> None:
    missing = [m for m in COMMAND_MODULES if not (ROOT / "rina_logs" / "commands" / f"{m}.py").exists()]
    assert missing == []


def test_top_level_help_lists_commands(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as info:
        main(["--help"])
    assert info.value.code == 0
    text = capsys.readouterr().out
    for cmd in _subcommands():
        if len(cmd) == 1:
            assert cmd[0] in text


@pytest.mark.parametrize("cmd", _subcommands(), ids=lambda c: " ".join(c))
def test_every_subcommand_has_help(cmd: list[str], capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as info:
        main([*cmd, "--help"])
    assert info.value.code == 0
    assert f"usage: rina-logs {' '.join(cmd)}" in capsys.readouterr().out


def test_console_script_runs() -> None:
    exe = Path(sys.executable).with_name("rina-logs")
    out = subprocess.run([str(exe), "--version"], capture_output=True, text=True, check=True)
    assert re.match(r"rina-logs \d+\.\d+\.\d+", out.stdout)


def test_every_package_directory_is_listed_in_pyproject() -> None:
    listed = set(tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]["packages"])
    roots = {
        "rina_logs": ROOT / "rina_logs",
        "rina_logs.importers": ROOT / "importers",
        "rina_logs.replay": ROOT / "replay",
    }
    found = set()
    for prefix, base in roots.items():
        for init in base.rglob("__init__.py"):
            rel = init.parent.relative_to(base).parts
            found.add(".".join((prefix, *rel)))
    assert found - listed == set(), "package directories missing from [tool.setuptools] packages"


def test_no_top_level_importers_or_replay_imports() -> None:
    offenders = []
    for py in ROOT.rglob("*.py"):
        if ".venv" in py.parts:
            continue
        for line in py.read_text(errors="replace").splitlines():
            if re.match(r"\s*(import|from)\s+(importers|replay)(\s|\.)", line):
                offenders.append(f"{py.relative_to(ROOT)}: {line.strip()}")
    assert offenders == []
