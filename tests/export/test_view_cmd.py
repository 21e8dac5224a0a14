"""``rina-logs view`` from the command line: success output, one-line errors and exit code 2."""

from __future__ import annotations

import json
from pathlib import Path

import pandas as pd
import pytest
import rerun as rr
from rerun.chunk import RrdReader

from rina_logs.cli import main


def _entity_rows(path: Path) -> dict[str, int]:
    rows: dict[str, int] = {}
    for chunk in RrdReader(str(path)).stream().to_chunks():
        if not chunk.is_static:
            rows[chunk.entity_path] = rows.get(chunk.entity_path, 0) + chunk.num_rows
    return rows


def test_view_saves_a_recording(run_file: Path, raw_run_file: Path, tmp_path: Path,
                                capsys: pytest.CaptureFixture[str]) -> None:  # fmt: skip
    out = tmp_path / "both.rrd"
    assert main(["view", str(run_file), str(raw_run_file), "--save", str(out)]) == 0
    assert f"wrote {out} (2 Run(s)); open it with: rerun {out}" in capsys.readouterr().out
    rows = _entity_rows(out)
    assert rows["/trot/legs/RR/yhat"] == 400 and rows["/raw/legs/RR/q"] == 200
    assert main(["view", str(run_file), "--save", str(out)]) == 2  # exists
    assert "output exists; pass --force" in capsys.readouterr().err
    assert main(["view", str(run_file), "--save", str(out), "--force", "--name", "field"]) == 0
    assert "/field/legs/FR/q" in _entity_rows(out)


@pytest.mark.parametrize(
    ("make_input", "extra", "message"),
    [
        (lambda d: d / "missing.parquet", [], "missing.parquet: no such Run file"),
        (lambda d: _write(d / "junk.parquet", b"not parquet at all"), [], "not a readable Parquet file"),
        (lambda d: _plain_parquet(d / "plain.parquet"), [], "has no 'rina_logs' metadata: not a Run"),
    ],
)
def test_bad_run_is_one_line_and_exit_2(make_input, extra, message, tmp_path: Path,  # type: ignore[no-untyped-def]
                                        capsys: pytest.CaptureFixture[str]) -> None:  # fmt: skip
    bad = make_input(tmp_path)
    assert main(["view", str(bad), "--save", str(tmp_path / "x.rrd"), *extra]) == 2
    err = capsys.readouterr().err
    assert err.startswith("error: ") and message in err and err.count("\n") == 1
    assert not (tmp_path / "x.rrd").exists()


def test_bad_options_are_one_line_and_exit_2(run_file: Path, tmp_path: Path,
                                             capsys: pytest.CaptureFixture[str]) -> None:  # fmt: skip
    out = str(tmp_path / "x.rrd")
    cases = [
        (["--diagnosis", str(tmp_path / "nope.json")], "nope.json: diagnosis file not found"),
        (
            ["--diagnosis", str(_write(tmp_path / "list.json", json.dumps([1, 2]).encode()))],
            "diagnosis file must hold a JSON object, got list",
        ),
        (["--name", "a", "--name", "b"], "got 2 name(s) for 1 Run(s)"),
        (["--model", str(tmp_path / "robot.sdf")], "robot.sdf: robot model file not found"),
    ]
    for extra, message in cases:
        assert main(["view", str(run_file), "--save", out, *extra]) == 2
        err = capsys.readouterr().err
        assert err.startswith("error: ") and message in err and err.count("\n") == 1, err
    assert not Path(out).exists()


def test_save_or_spawn_is_required(run_file: Path, capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as exc:
        main(["view", str(run_file)])
    assert exc.value.code == 2
    assert "one of the arguments --save --spawn is required" in capsys.readouterr().err


def _write(path: Path, data: bytes) -> Path:
    path.write_bytes(data)
    return path


def _plain_parquet(path: Path) -> Path:
    pd.DataFrame({"t_ns": [0, 1], "q_FR_hip": [0.0, 0.1]}).to_parquet(path)
    return path


def test_spawn_streams_the_same_recording(run_file: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
                                          capsys: pytest.CaptureFixture[str]) -> None:  # fmt: skip
    """--spawn logs into a viewer connection; here the connection is swapped for a file sink to read it back."""
    sink = tmp_path / "spawned.rrd"

    def file_instead_of_viewer(*, recording: rr.RecordingStream, **kw: object) -> None:
        recording.save(str(sink))

    monkeypatch.setattr(rr, "spawn", file_instead_of_viewer)
    monkeypatch.setenv("DISPLAY", ":0")  # view refuses --spawn at once where no window can open
    assert main(["view", str(run_file), "--spawn"]) == 0
    assert "streamed 1 Run(s) to the rerun viewer" in capsys.readouterr().out
    assert _entity_rows(sink)["/trot/legs/FR/q"] == 400


def test_spawn_failure_is_one_line(run_file: Path, monkeypatch: pytest.MonkeyPatch,
                                   capsys: pytest.CaptureFixture[str]) -> None:  # fmt: skip
    def no_viewer(**kw: object) -> None:
        raise RuntimeError("Failed to find Rerun Viewer executable in PATH.\n\n    You can install ...\n")

    monkeypatch.setattr(rr, "spawn", no_viewer)
    monkeypatch.setenv("DISPLAY", ":0")
    assert main(["view", str(run_file), "--spawn"]) == 2
    err = capsys.readouterr().err
    assert err == (
        "error: could not stream to a rerun viewer (Failed to find Rerun Viewer executable in PATH.): "
        "write a .rrd file instead (--save FILE.rrd)\n"
    )
