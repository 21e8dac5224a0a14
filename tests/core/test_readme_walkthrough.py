"""The README's "your own bag" walkthrough runs as written, on a ROS 1 bag the twin writes with a hidden effect."""

from __future__ import annotations

import json
import re
import shlex
from pathlib import Path

import pytest

from rina_logs.cli import build_parser, main

ROOT = Path(__file__).resolve().parents[2]


def walkthrough_commands(readme: Path) -> list[list[str]]:
    """Return the argv of every `rina-logs` line between the README's walkthrough markers."""
    text = readme.read_text()
    match = re.search(r"<!-- walkthrough:begin -->\s*```bash\n(.*?)```\s*<!-- walkthrough:end -->", text, re.S)
    assert match, "README.md lost its walkthrough block"
    lines = [line.strip() for line in match.group(1).splitlines() if line.strip() and not line.startswith("#")]
    assert all(line.startswith("rina-logs ") for line in lines), lines
    return [shlex.split(line)[1:] for line in lines]


def test_readme_walkthrough_commands_are_valid_cli() -> None:
    # the fast variant of the run below: the six commands parse with the CLI's own parser, each to its verb
    commands = walkthrough_commands(ROOT / "README.md")
    assert [c[0] for c in commands] == ["inspect", "import", "inspect", "estimate", "diagnose", "view"]
    for argv in commands:
        args = build_parser(argv).parse_args(argv)
        assert args.command == argv[0] and callable(args.func), argv


@pytest.mark.acceptance  # a twin bag through all six commands (~30 s)
def test_readme_walkthrough_runs_on_a_twin_bag(tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
                                               capsys: pytest.CaptureFixture[str]) -> None:  # fmt: skip
    monkeypatch.chdir(tmp_path)  # the README's relative paths (my_robot.bag, work/...) land in tmp_path
    monkeypatch.setenv("RERUN_ANALYTICS", "0")
    # the legacy twin: a plant with only the injected friction (go1 adds armature and friction on every joint)
    assert main(["twin", "run", "--scenario", "mount", "--twin", "legacy", "--profile", "forward", "--duration", "4",
                 "--rate", "250", "--effect", "joint_friction:joints=FR_*,coulomb=0.3,viscous=0.05", "--undeclared",
                 "--no-progress", "--out", "my_robot.bag"]) == 0  # fmt: skip
    commands = walkthrough_commands(ROOT / "README.md")
    assert [c[0] for c in commands] == ["inspect", "import", "inspect", "estimate", "diagnose", "view"]
    for argv in commands:
        assert main(argv) == 0, argv
    printed = capsys.readouterr().out
    assert "/joint_states" in printed  # inspect of the bag lists its topics
    results = json.loads((tmp_path / "work" / "diag" / "results.json").read_text())
    (entry,) = results["runs"]
    assert entry["significant"] and [(e["effect"], e["target"]) for e in entry["effects"]] == [
        ("joint_friction", "FR leg")
    ]
    assert (tmp_path / "work" / "my_robot.rrd").stat().st_size > 50_000
