"""Every command checks its inputs and --out before any work, and answers common mistakes in one clear line."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from mcap.writer import Writer as McapWriter

from rina_logs.cli import build_parser, main
from rina_logs.datasets import DatasetOptions, split_mask
from rina_logs.diagnose.report import param_text


def _one_error(capsys: pytest.CaptureFixture[str]) -> str:
    err = capsys.readouterr().err
    lines = [ln for ln in err.splitlines() if ln.startswith(("error:", "internal error:", "Traceback"))]
    assert len(lines) == 1 and lines[0].startswith("error: "), err
    return lines[0]


def _commands(tmp: Path, raw_log: Path, run_file: Path, out: str) -> dict[str, list[str]]:
    """Return one argv per command that writes --out (model/dataset paths need not exist: --out is checked first)."""
    samples = tmp / "samples"
    samples.mkdir(exist_ok=True)
    return {
        "import": ["import", str(raw_log), "--out", out],
        "estimate": ["estimate", str(run_file), "--out", out],
        "dataset build": ["dataset", "build", str(run_file), "--out", out],
        "train": ["train", "mlp", str(tmp / "dataset"), "--out", out],
        "evaluate": ["evaluate", str(tmp / "model"), str(tmp / "dataset"), "--out", out],
        "replay": ["replay", str(run_file), "--model", str(tmp / "model"), "--out", out],
        "compare": ["compare", "--model", str(tmp / "model"), "--out", out],
        "compare --open-loop": ["compare", "--open-loop", str(run_file), "--model", str(tmp / "model"), "--out", out],
        "diagnose": ["diagnose", str(run_file), "--out", out],
        "demo": ["demo", "--samples", str(samples), "--out", out],
    }


def test_out_naming_an_existing_file_is_refused_by_every_command(
    tmp_path: Path, raw_log: Path, run_file: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    a_file = tmp_path / "taken.txt"
    a_file.write_text("not a folder")
    capsys.readouterr()
    for name, argv in _commands(tmp_path, raw_log, run_file, str(a_file)).items():
        assert main(argv) == 2, name
        line = _one_error(capsys)
        assert line == f"error: {a_file}: --out names an existing file, but it must be a folder; give a folder name", (
            name,
            line,
        )
    assert a_file.read_text() == "not a folder"


def test_out_naming_a_folder_where_a_file_is_needed(
    tmp_path: Path, run_file: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    folder = tmp_path / "sim.mcap"
    folder.mkdir()
    assert main(["twin", "run", "--scenario", "mount", "--out", str(folder)]) == 2
    assert "--out names an existing folder, but it must be a file" in _one_error(capsys)
    rrd = tmp_path / "rec.rrd"
    rrd.mkdir()
    assert main(["view", str(run_file), "--save", str(rrd)]) == 2
    assert "--save names an existing folder, but it must be a file" in _one_error(capsys)


def test_existing_output_without_force_is_refused_before_any_work(
    tmp_path: Path, run_file: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    model = tmp_path / "model"
    model.mkdir()
    (model / "weights.safetensors").write_bytes(b"old")
    # the dataset does not exist: had training (or loading) started, the error would be about the dataset
    assert main(["train", "rina", str(tmp_path / "no_dataset"), "--out", str(model)]) == 2
    assert _one_error(capsys) == f"error: {model}: output folder exists; pass --force to replace it"
    est = tmp_path / "est"
    est.mkdir()
    (est / "walk.parquet").write_bytes(b"old")
    assert main(["estimate", str(run_file), "--out", str(est)]) == 2
    assert _one_error(capsys) == f"error: {est / 'walk.parquet'}: output exists; pass --force to replace it"
    assert (est / "walk.parquet").read_bytes() == b"old"


def test_out_equal_to_an_input_is_refused(tmp_path: Path, raw_log: Path, run_file: Path,
                                          capsys: pytest.CaptureFixture[str]) -> None:  # fmt: skip
    before = run_file.read_bytes()
    assert main(["estimate", str(run_file), "--out", str(run_file.parent), "--force"]) == 2
    assert f"the output would replace the input {run_file}" in _one_error(capsys)
    assert run_file.read_bytes() == before
    assert main(["import", str(raw_log.parent), "--out", str(raw_log.parent)]) == 2
    assert "--out is also an input" in _one_error(capsys)


def test_out_naming_one_parquet_file_writes_it_for_one_input_and_is_refused_for_several(
    tmp_path: Path, raw_log: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    run = tmp_path / "walk_run.parquet"
    assert main(["import", str(raw_log), "--out", str(run)]) == 0
    assert run.is_file() and main(["inspect", str(run)]) == 0  # the Run itself, not a folder named *.parquet
    est = tmp_path / "walk_est.parquet"
    assert main(["estimate", str(run), "--out", str(est)]) == 0
    assert est.is_file()
    capsys.readouterr()
    other = raw_log.with_name("other.mcap")
    other.write_bytes(raw_log.read_bytes())
    many = tmp_path / "many.parquet"
    assert main(["import", str(raw_log.parent), "--out", str(many)]) == 2
    assert _one_error(capsys) == (
        f"error: --out {many}: a .parquet file holds one Run, but 2 inputs were given; give a folder"
    )
    assert not many.exists()


def test_a_failed_import_leaves_no_empty_out_folder(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    broken = tmp_path / "broken.mcap"
    broken.write_bytes(b"\x89MCAP0\r\n" + b"\x00" * 64)
    out = tmp_path / "runs"
    assert main(["import", str(broken), "--out", str(out)]) == 2
    assert not out.exists()
    assert capsys.readouterr().err.startswith(f"error: {broken}")


@pytest.mark.parametrize("argv", [["estimate", "{log}", "--out", "{tmp}/e"], ["view", "{log}", "--save", "{tmp}/v.rrd"],
                                  ["dataset", "build", "{log}", "--out", "{tmp}/d"]], ids=lambda a: a[0])  # fmt: skip
def test_a_raw_log_given_for_a_run_says_to_import_it(
    argv: list[str], tmp_path: Path, raw_log: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    assert main([a.format(log=raw_log, tmp=tmp_path) for a in argv]) == 2
    assert _one_error(capsys) == (f"error: {raw_log}: this is a raw mcap log, not a Run; import it first: "
                                  f"rina-logs import {raw_log} --out DIR")  # fmt: skip
    assert main([a.format(log=raw_log.parent, tmp=tmp_path) for a in argv]) == 2
    assert f"folder holds raw logs, not Runs; import them first: rina-logs import {raw_log.parent}" in _one_error(
        capsys
    )


def test_a_folder_of_runs_is_accepted(tmp_path: Path, run_file: Path, capsys: pytest.CaptureFixture[str]) -> None:
    rrd = tmp_path / "all.rrd"
    assert main(["view", str(run_file.parent), "--save", str(rrd)]) == 0
    assert rrd.stat().st_size > 0
    assert "(1 Run(s))" in capsys.readouterr().out


def test_view_spawn_without_a_display_fails_at_once(
    run_file: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    assert main(["view", str(run_file), "--spawn"]) == 2
    line = _one_error(capsys)
    assert "no display for the rerun viewer" in line and "--save FILE.rrd" in line


def test_twin_run_names_the_allowed_suffixes(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "x.txt"
    assert main(["twin", "run", "--scenario", "mount", "--out", str(out)]) == 2
    assert _one_error(capsys) == f"error: {out}: --out must end in one of .mcap, .db3, .bag, .csv, .lcm; got '.txt'"
    assert not out.exists()


def test_compare_with_nothing_to_compare_is_an_error(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["compare", "--out", str(tmp_path / "c")]) == 2
    assert "nothing to compare with the uncompensated controller: give --model MODEL" in _one_error(capsys)
    assert not (tmp_path / "c").exists()


def test_replay_uses_the_same_default_laws_as_compare() -> None:
    replay = build_parser(["replay"]).parse_args(["replay", "r.parquet", "--model", "m", "--out", "o"])
    compare = build_parser(["compare"]).parse_args(["compare", "--out", "o"])
    assert replay.law == compare.law == ["ls", "kalman"]


def test_compare_defaults_to_the_closed_loop_adaptation_and_replay_to_the_open_loop_one() -> None:
    from rina_logs.commands.replay_cmd import adaptation_from_args
    from rina_logs.models.adaptation import CLOSED_LOOP_ADAPTATION, AdaptationConfig

    replay = build_parser(["replay"]).parse_args(["replay", "r.parquet", "--model", "m", "--out", "o"])
    compare = build_parser(["compare"]).parse_args(["compare", "--out", "o"])
    assert adaptation_from_args(replay) == AdaptationConfig()
    assert adaptation_from_args(compare, defaults=CLOSED_LOOP_ADAPTATION) == CLOSED_LOOP_ADAPTATION
    assert (CLOSED_LOOP_ADAPTATION.ridge, CLOSED_LOOP_ADAPTATION.kalman_forget) == (3e3, 0.002)  # README issue 16
    assert compare.ridge is None  # filled in by the mode that runs: compare --open-loop keeps the open loop's
    given = build_parser(["compare"]).parse_args(["compare", "--out", "o", "--ridge", "1e3", "--kalman-forget", "0"])
    cfg = adaptation_from_args(given, "kalman", CLOSED_LOOP_ADAPTATION)
    assert (cfg.ridge, cfg.kalman_forget, cfg.law, cfg.beta) == (1e3, 0.0, "kalman", CLOSED_LOOP_ADAPTATION.beta)


def test_compare_open_loop_keeps_the_open_loop_adaptation() -> None:
    from rina_logs.commands.compare_cmd import adaptation_of
    from rina_logs.models.adaptation import CLOSED_LOOP_ADAPTATION, AdaptationConfig

    parse = build_parser(["compare"]).parse_args
    assert adaptation_of(parse(["compare", "--out", "o"])) == CLOSED_LOOP_ADAPTATION
    assert adaptation_of(parse(["compare", "--open-loop", "r.parquet", "--out", "o"])) == AdaptationConfig()
    opened = adaptation_of(parse(["compare", "--open-loop", "r.parquet", "--out", "o", "--ridge", "1e4"]), "kalman")
    assert (opened.ridge, opened.law, opened.kalman_forget) == (1e4, "kalman", 0.0)


def _equal_stamp_mcap(path: Path) -> Path:
    with path.open("wb") as f:
        w = McapWriter(f)
        w.start()
        schema = w.register_schema("Example", "jsonschema", b"{}")
        channel = w.register_channel("/example", "json", schema)
        for i in range(10):  # ten messages stamped 0..9 ns, as the mcap conformance file TenMessages
            w.add_message(channel, log_time=i, publish_time=i, data=json.dumps({"i": i}).encode())
        w.finish()
    return path


def test_inspect_rate_of_messages_without_a_time_span_is_unknown(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    log = _equal_stamp_mcap(tmp_path / "ten.mcap")
    assert main(["inspect", str(log)]) == 0
    out = capsys.readouterr().out
    assert "n/a Hz" in out and "1000000000" not in out, out
    assert main(["inspect", str(log), "--json"]) == 0
    listing = json.loads(capsys.readouterr().out)
    assert [t["rate_hz"] for t in listing["topics"]] == [None]


def test_inspect_rate_of_a_real_log_is_its_rate(raw_log: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["inspect", str(raw_log), "--json"]) == 0
    rates = {t["topic"]: t["rate_hz"] for t in json.loads(capsys.readouterr().out)["topics"]}
    assert rates["/joint_states"] == pytest.approx(250.0, rel=1e-3)


def test_inspect_of_a_csv_run_lists_each_topic_line_once(
    tmp_path: Path, csv_log: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(["import", str(csv_log), "--out", str(tmp_path / "runs")]) == 0
    capsys.readouterr()
    assert main(["inspect", str(tmp_path / "runs" / "walk.parquet")]) == 0
    stats = [ln for ln in capsys.readouterr().out.splitlines() if ln.startswith("  csv:")]
    assert len(stats) == 1, stats


def test_a_short_run_is_split_near_the_asked_fraction() -> None:
    t = np.arange(1900) / 500.0  # 3.8 s: in 2 s blocks only a 50/50 split was possible (train 950 / val 950)
    for seed in range(5):
        train, val = split_mask(t, DatasetOptions(val_fraction=0.2), seed)
        share = val.sum() / (train.sum() + val.sum())
        assert 0.1 <= share <= 0.3, (seed, int(train.sum()), int(val.sum()))
    long_t = np.arange(60 * 500) / 500.0  # long Runs keep their 2 s blocks
    train, val = split_mask(long_t, DatasetOptions(val_fraction=0.2), 0)
    assert 0.15 <= val.sum() / (train.sum() + val.sum()) <= 0.25


def test_diagnosis_parameters_print_without_stray_units_and_say_fixed() -> None:
    assert param_text("scale", 0.8204, 0.0123, "1") == "scale = 0.820 ± 0.012"
    assert param_text("viscous", 0.311, 0.045, "N·m·s/rad") == "viscous = 0.311 ± 0.045 N·m·s/rad"
    assert param_text("offset", 0.02, 0.0, "m") == "offset = 0.02 m (fixed)"
