"""Thread counts that survive a busy machine, and a loss plot a reader can read."""

from __future__ import annotations

import pytest
import torch
from matplotlib import pyplot as plt

from rina_logs.cli import main
from rina_logs.datasets import Dataset
from rina_logs.errors import ConfigError
from rina_logs.models.checkpoint import loss_figure
from rina_logs.models.threads import THREADS_ENV, apply_threads, resolve_threads, usable_cpus
from rina_logs.models.train import TrainConfig, train


def test_threads_default_to_one_and_follow_the_flag_then_the_environment(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.delenv(THREADS_ENV, raising=False)
    assert resolve_threads(None) == 1
    monkeypatch.setenv(THREADS_ENV, "0")
    assert resolve_threads(None) == 0  # torch's own default
    monkeypatch.setenv(THREADS_ENV, "2")
    assert resolve_threads(None) == min(2, usable_cpus())
    assert resolve_threads(1) == 1  # the flag wins over the environment
    assert resolve_threads(10_000) == usable_cpus()  # never more threads than CPUs this process may use
    before = torch.get_num_threads()
    try:
        assert apply_threads(1) == 1 == torch.get_num_threads()
    finally:
        torch.set_num_threads(before)


def test_bad_thread_counts_are_one_line_errors(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv(THREADS_ENV, "two")
    with pytest.raises(ConfigError, match=f"{THREADS_ENV} must be a whole number of threads, got 'two'"):
        resolve_threads(None)
    with pytest.raises(ConfigError, match=r"^threads must be >= 0 \(0: torch's default\), got -1$"):
        resolve_threads(-1)


def test_train_cli_rejects_a_negative_thread_count(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["train", "mlp", "nowhere", "--out", "nowhere_model", "--threads", "-3"]) == 2
    err = capsys.readouterr().err
    assert err == "error: threads must be >= 0 (0: torch's default), got -3 (--threads)\n"


def test_loss_curve_has_many_points_plain_ticks_and_a_legend_of_its_own_kind(
    dataset: Dataset, tiny: dict[str, object]
) -> None:
    opts = {**tiny, "eval_every": 0}
    for kind in ("rina", "mlp"):
        # 50 steps (half the time of 100): the automatic interval is then 1 step, still 50 points, not 1
        result = train(dataset, TrainConfig(kind=kind, steps=50, **opts), progress=False)  # type: ignore[arg-type]
        assert [row["step"] for row in result.curves] == [float(s) for s in range(1, 51)]
        fig = loss_figure(result.curves, f"{kind} on ds", kind)
        fig.canvas.draw()
        ax = fig.axes[0]
        labels = [t.get_text() for t in ax.get_yticklabels() + ax.get_yticklabels(minor=True) if t.get_text()]
        assert labels and not any("10^" in s or "times" in s or "×" in s for s in labels), labels
        legend = [t.get_text() for t in ax.get_legend().get_texts()]
        assert any("M*" in s for s in legend) == (kind == "rina"), legend
        plt.close(fig)
    assert TrainConfig(steps=6000).eval_interval() == 100 and TrainConfig(steps=20).eval_interval() == 1
    assert TrainConfig(steps=100).eval_interval() == 2
