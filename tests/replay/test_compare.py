"""Comparison tables, radar plots, recovery time and the compare CLI (open loop and a tiny closed loop)."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from rina_logs.cli import main
from rina_logs.errors import ConfigError
from rina_logs.replay.compare import MethodSpec, TrialResult, plan_trials
from rina_logs.replay.metrics import recovery_time
from rina_logs.replay.plots import radar_png
from rina_logs.replay.tables import table_data, table_markdown


def _result(cond: str, label: str, lin: float, ang: float, *, fell: bool = False, seed: int = 0) -> TrialResult:
    spec = {"WBIC": "none", "RINA": "rina:m", "MLP": "mlp:m"}[label]
    return TrialResult(cond, "concrete", spec, label, seed, lin, ang, [lin, lin / 2, 0.01], [0.1, 0.1, ang], fell,
                       1.0 if fell else None, 10.0, 1.0)  # fmt: skip


def test_table_averages_improvement_and_failure_marks() -> None:
    res = [
        _result("5lb", "WBIC", 0.10, 0.40),
        _result("5lb", "RINA", 0.08, 0.38),
        _result("5lb-F", "WBIC", 0.12, 0.50),
        _result("5lb-F", "RINA", 0.09, 0.45, fell=True),
        _result("5lb-F", "RINA", 0.11, 0.47, seed=1),
        _result("5lb-F", "MLP", math.nan, math.nan, fell=True),
    ]
    data = table_data(res, ["5lb", "5lb-F"], ["WBIC", "RINA", "MLP"])
    ood = data["averages"]["ood"]
    assert ood["RINA"]["linear"] == pytest.approx(0.10)  # mean over seeds
    assert ood["RINA"]["linear_improvement_pct"] == pytest.approx(100 * (0.12 - 0.10) / 0.12)
    everything = data["averages"]["all"]
    assert everything["RINA"]["linear"] == pytest.approx((0.08 + 0.10) / 2)
    md = table_markdown(res, ["5lb", "5lb-F"], ["WBIC", "RINA", "MLP"])
    assert "| 5lb-F | 0.120 | 0.100† | ✗ (fell < 1 s) |" in md
    assert "% Im. (OOD avg.)" in md and "16.67%" in md
    # three-axis figures: the RMSE of the error vector, from the per-axis RMSEs (x, y, z = lin, lin/2, 0.01)
    five_lb = data["averages"]["all"]["WBIC"]
    assert everything["RINA"]["linear_3d"] == pytest.approx(
        (math.hypot(0.08, 0.04, 0.01) + (math.hypot(0.09, 0.045, 0.01) + math.hypot(0.11, 0.055, 0.01)) / 2) / 2
    )
    assert five_lb["angular_3d"] == pytest.approx((math.hypot(0.1, 0.1, 0.4) + math.hypot(0.1, 0.1, 0.5)) / 2)
    assert "All three axes" in md and "RINA lin3 (m/s)" in md


def test_radar_png_is_an_image() -> None:
    res = [_result("5lb", "WBIC", 0.10, 0.40), _result("5lb", "RINA", 0.08, 0.38)]
    png = radar_png(res, ["WBIC", "RINA"], [None], "test")
    assert png[:8] == b"\x89PNG\r\n\x1a\n" and len(png) > 10_000


def test_recovery_time_of_an_exponential_decay() -> None:
    t = np.arange(0, 12, 0.002)
    level = np.where(t < 4.0, 1.0, 0.5 + 4.0 * np.exp(-(t - 4.0) / 0.5))
    err = level[:, None] * np.sign(np.sin(2 * np.pi * 50 * t))[:, None] * np.ones((1, 12))
    out = recovery_time(t, err, 4.0, window_s=0.1, tol=0.2, steady_s=2.0)
    # 4 e^(−τ/0.5) = 0.2 · 0.5 at τ = 0.5 ln 40 ≈ 1.84 s; the trailing 0.1 s window adds up to 0.1 s
    assert out["steady_rmse"] == pytest.approx(0.5, rel=0.02)
    assert 1.8 < float(out["recovery_s"]) < 1.97


def test_plan_rejects_unknown_conditions() -> None:
    with pytest.raises(ConfigError, match="unknown payload '3lb'"):
        plan_trials(["3lb"], ["concrete"], [MethodSpec("none")], [0], profile="indoor")


def test_feed_reaches_every_trial_and_an_unknown_one_is_refused() -> None:
    from rina_logs.replay.compare import with_feed
    from rina_logs.replay.twin.compensator import NoCompensation

    trials = plan_trials(["5lb"], ["concrete"], [MethodSpec("none")], [0, 1], profile="indoor", feed="torque")
    assert [t.feed for t in trials] == ["torque", "torque"]
    comp = with_feed(NoCompensation(), "mpc")
    assert getattr(comp, "feed") == "mpc" and with_feed(None, "mpc") is None  # noqa: B009
    with pytest.raises(ConfigError, match="feed 'wrench' is unknown; known: torque, mpc"):
        with_feed(NoCompensation(), "wrench")
    with pytest.raises(ConfigError, match="feed 'wrench' is unknown"):  # before any simulation
        plan_trials(["5lb"], ["concrete"], [MethodSpec("none")], [0], profile="indoor", feed="wrench")


def test_twin_preset_reaches_every_trial_its_name_and_an_unknown_one_is_refused() -> None:
    from rina_logs.replay.compare import trial_name

    trials = plan_trials(["5lb"], ["concrete"], [MethodSpec("none")], [0], profile="indoor", twin="go1-calibrated")
    assert [t.twin for t in trials] == ["go1-calibrated"]
    assert trial_name(trials[0]) == "concrete_5lb_none_seed0_indoor_ideal_full_go1-calibrated"
    default = plan_trials(["5lb"], ["concrete"], [MethodSpec("none")], [0], profile="indoor")[0]
    assert default.twin == "go1" and "go1" not in trial_name(default)  # the default's trial names are unchanged
    with pytest.raises(ConfigError, match="unknown twin preset 'go2'"):
        plan_trials(["5lb"], ["concrete"], [MethodSpec("none")], [0], profile="indoor", twin="go2")


def test_compare_open_loop_cli(replay_files: dict[str, Path], tmp_path: Path) -> None:
    out = tmp_path / "cmp"
    argv = ["compare", "--open-loop", str(replay_files["run"]), "--model", str(replay_files["rina"]),
            str(replay_files["mlp"]), "--ridge", "0.01", "--out", str(out)]  # fmt: skip
    assert main(argv) == 0
    report = (out / "report.md").read_text()
    assert "Regenerate: `rina-logs compare" in report and "% Im. over zero" in report
    header = next(line for line in report.splitlines() if line.startswith("| Run |"))
    assert "zero removed" not in header and "rina:rina_tiny removed" in header  # zero removes 0 % by definition
    regenerate = next(line for line in report.splitlines() if line.startswith("Regenerate:"))
    for flag in ("--open-loop", "--ridge 0.01", "--law"):
        assert flag in regenerate
    for closed_loop_only in ("--seeds", "--table", "--realism", "--drop-duration", "--jobs", "--drop-profile"):
        assert closed_loop_only not in regenerate
    res = json.loads((out / "results.json").read_text())
    runs = res["runs"]
    (only,) = runs.values()
    assert set(only) == {"zero", "rina:rina_tiny", "rina-kalman:rina_tiny", "mlp:mlp_tiny"}
    assert only["rina:rina_tiny"]["rmse"] < only["zero"]["rmse"]


def test_compare_open_loop_between_urls_equals_local(replay_files: dict[str, Path], tmp_path: Path, capsys) -> None:
    import shutil

    shutil.copy(replay_files["run"], tmp_path / "run.parquet")
    opts = ["--model", str(replay_files["rina"]), "--law", "ls", "--jobs", "1"]
    local, out = tmp_path / "local", f"dir://cmp::{tmp_path.as_uri()}"
    assert main(["compare", "--open-loop", str(tmp_path / "run.parquet"), *opts, "--out", str(local)]) == 0
    given = f"dir://run.parquet::{tmp_path.as_uri()}"
    assert main(["compare", "--open-loop", given, *opts, "--out", out]) == 0
    assert f"wrote dir://cmp/report.md::{tmp_path.as_uri()}" in capsys.readouterr().out
    assert sorted(p.name for p in (tmp_path / "cmp").iterdir()) == ["report.md", "results.json"]
    at, want = (
        json.loads((tmp_path / "cmp" / "results.json").read_text()),
        json.loads((local / "results.json").read_text()),
    )
    assert at["runs"] == want["runs"] and at["average_rmse"] == want["average_rmse"]
    assert at["command"] == want["command"].replace(str(tmp_path / "run.parquet"), given).replace(str(local), out)


def test_compare_closed_loop_cli_tiny(replay_files: dict[str, Path], tmp_path: Path) -> None:
    out = tmp_path / "cl"
    argv = ["compare", "--conditions", "5lb-F", "--seeds", "0", "--duration", "1.3", "--model",
            str(replay_files["rina"]), "--law", "ls", "--gamma", "1", "--out", str(out)]  # fmt: skip
    assert main(argv) == 0
    res = json.loads((out / "results.json").read_text())
    assert [t["label"] for t in res["trials"]] == ["WBIC", "RINA"]
    assert all(math.isfinite(t["linear"]) and t["sim_seconds"] == pytest.approx(1.3) for t in res["trials"])
    assert "WBIC lin (m/s)" in (out / "report.md").read_text() and (out / "radar.png").stat().st_size > 10_000
    assert all(0.0 < t["extra"]["max_tilt"] < 0.5 and t["extra"]["fall_reason"] is None for t in res["trials"])
    assert "| WBIC | 0/1 | 0 |" in (out / "report.md").read_text()  # how near each method came to failing
    assert main(argv) == 2  # the report exists: refuses without --force


def test_failure_margins_count_safety_stops_and_the_largest_tilt_of_the_runs_that_stood() -> None:
    from rina_logs.replay.compare import TrialResult
    from rina_logs.replay.compare_report import failure_margins

    def trial(label: str, tilt: float, reason: str | None) -> TrialResult:
        return TrialResult("10lb-L", "concrete", label.lower(), label, 0, 0.1, 0.1, [0.0] * 3, [0.0] * 3,
                           fell=reason is not None, fell_at=None if reason is None else 20.0, sim_seconds=20.0,
                           wall_seconds=1.0, extra={"max_tilt": tilt, "fall_reason": reason})  # fmt: skip

    stop = "safety stop: estimated roll -0.50 rad (the controller stops at 0.5 rad)"
    runs = [trial("WBIC", 0.46, None), trial("WBIC", 0.51, stop), trial("MLP", 0.9, "roll +0.9 rad")]
    text = "\n".join(failure_margins([*runs, trial("RINA", 0.31, None), trial("RINA", 0.28, None)]))
    assert "| WBIC | 1/2 | 1 | 0.46 |" in text and "| MLP | 1/1 | 0 | – |" in text
    assert "| RINA | 0/2 | 0 | 0.31 |" in text
    assert failure_margins([]) == []


def test_compare_closed_loop_runs_on_the_twin_preset_it_is_given(tmp_path: Path) -> None:
    argv = ["compare", "--conditions", "5lb-F", "--seeds", "0", "--duration", "1.2", "--oracle", "--out"]
    assert main([*argv, str(tmp_path / "go1")]) == 0
    assert main([*argv, str(tmp_path / "cal"), "--twin", "go1-calibrated"]) == 0
    go1, cal = (json.loads((tmp_path / d / "results.json").read_text()) for d in ("go1", "cal"))
    assert cal["parameters"]["twin"] == "go1-calibrated" and go1["parameters"]["twin"] == "go1"
    assert "--twin go1-calibrated" in cal["command"]
    assert "Twin preset: `go1-calibrated`" in (tmp_path / "cal" / "report.md").read_text()
    assert cal["trials"][0]["linear"] != go1["trials"][0]["linear"]  # another controller and plant ran


def test_seeds_that_repeat_each_other_are_detected() -> None:
    from rina_logs.replay.compare_report import seeds_repeat

    same = [_result("5lb", "WBIC", 0.10, 0.40, seed=s) for s in (0, 1)]
    assert seeds_repeat(same)
    assert not seeds_repeat(same[:1])  # one seed: nothing to compare
    assert not seeds_repeat([*same, _result("5lb", "RINA", 0.08, 0.3), _result("5lb", "RINA", 0.09, 0.3, seed=1)])


def test_radar_layout_keeps_titles_ticks_and_legend_apart() -> None:
    from matplotlib import pyplot as plt

    from rina_logs.replay.plots import radar_figure

    labels = ["WBIC", "RINA", "MLP"]
    res = [_result("5lb", lab, 0.10 - 0.01 * i, 0.40 - 0.02 * i) for i, lab in enumerate(labels)]
    fig = radar_figure(res, labels, [None], "Table I analogue: per-axis RMSE")
    fig.canvas.draw()
    renderer = fig.canvas.get_renderer()  # type: ignore[attr-defined]
    titles = [ax.title.get_window_extent(renderer) for ax in fig.axes]
    (legend,) = fig.legends
    box = legend.get_window_extent(renderer)
    assert not any(box.overlaps(t) for t in titles)  # the legend used to sit on the right-hand title
    for ax in fig.axes:
        ticks = [lab.get_window_extent(renderer) for lab in ax.get_yticklabels() if lab.get_text()]
        assert len(ticks) >= 2
        assert not any(a.overlaps(b) for i, a in enumerate(ticks) for b in ticks[i + 1 :])
        assert all(fig.bbox.contains(t.x0, t.y0) and fig.bbox.contains(t.x1, t.y1) for t in titles)
    plt.close(fig)
