"""Datasets: Parquet layout, block split without straddling, normalisation, refusals and tamper checks."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from rina_logs.datasets import Dataset, DatasetOptions, build_dataset, load_dataset, split_mask
from rina_logs.errors import ConfigError, MissingField, OutputExists, SchemaError
from rina_logs.run import Run, read_run


def test_layout_is_readable_by_pandas(dataset: Dataset) -> None:
    train = pd.read_parquet(dataset.path / "train.parquet")
    assert {"run", "t", "condition"} <= set(train.columns)
    assert len([c for c in train.columns if c.startswith("x_")]) == 45
    assert len([c for c in train.columns if c.startswith("y_")]) == 12
    assert dataset.meta.conditions == ["0lb_C", "10lb_C", "5lb_C"]
    info = dataset.meta.condition_info["10lb_C"]
    assert info["mass_kg"] == pytest.approx(1.5 + 10 * 0.45359237)
    assert len(dataset.meta.runs) == 3 and all(len(r["sha256"]) == 64 for r in dataset.meta.runs)
    assert dataset.meta.runs[0]["sources"][:3] == ["est_linvel", "est_quat", "est_angvel"]


def test_load_round_trip(dataset: Dataset) -> None:
    again = load_dataset(dataset.path)
    assert again.meta == dataset.meta
    for split in ("train", "val"):
        x, y, c = again.arrays(split)
        x0, y0, c0 = dataset.arrays(split)
        np.testing.assert_array_equal(x, x0)
        np.testing.assert_array_equal(y, y0)
        np.testing.assert_array_equal(c, c0)


def test_values_come_from_the_run(dataset: Dataset, train_runs: list[Run]) -> None:
    rows = dataset.rows("train")
    first = rows[rows["run"] == 0].iloc[:50]
    run = train_runs[0]
    index = np.searchsorted(run.t, first["t"].to_numpy())
    np.testing.assert_allclose(first[dataset.y_columns].to_numpy(), run.array("res")[index])
    np.testing.assert_allclose(first["x_q_FR_calf"].to_numpy(), run.table["q_FR_calf"].to_numpy()[index])


def test_normalisation_is_train_statistics(dataset: Dataset) -> None:
    x, y, _ = dataset.arrays("train")
    np.testing.assert_allclose(dataset.meta.normalisation["x_mean"], x.mean(0), rtol=1e-10, atol=1e-12)
    np.testing.assert_allclose(dataset.meta.normalisation["y_std"], y.std(0), rtol=1e-10)
    assert min(dataset.meta.normalisation["x_std"]) >= 1e-3  # near-constant columns are floored


def test_split_uses_whole_blocks_with_a_gap() -> None:
    opts = DatasetOptions(val_fraction=0.25, block_s=1.0, gap_s=0.1)
    t = np.arange(0, 20, 0.01)
    train, val = split_mask(t, opts, seed=3)
    assert not (train & val).any()
    assert 0.15 < val.mean() < 0.3
    block = np.floor(t).astype(int)
    for b in np.unique(block):  # a block is never split between train and validation
        assert not (train[block == b].any() and val[block == b].any())
    t_train, t_val = t[train], t[val]
    gap = np.min(np.abs(t_train[:, None] - t_val[None, :]))
    assert gap >= 2 * 0.1 - 0.011  # neighbouring samples never straddle the split


def test_undeclared_payload_is_refused_naming_the_file(run_dir: Path, tmp_path: Path) -> None:
    runs = [read_run(run_dir / "0lb_C.parquet"), read_run(run_dir / "undeclared.parquet")]
    with pytest.raises(ConfigError, match=r"undeclared\.parquet: payload is undeclared"):
        build_dataset(runs, tmp_path / "ds")
    assert not (tmp_path / "ds").exists()


def test_run_without_residual_is_refused(train_runs: list[Run], tmp_path: Path) -> None:
    bare = Run(
        table=train_runs[0].table.drop(columns=[c for c in train_runs[0].table if c.startswith("res_")]),
        meta=train_runs[0].meta,
        path=Path("bare.parquet"),
    )
    with pytest.raises(MissingField, match=r"bare\.parquet: Run has no residual columns res_\*"):
        build_dataset([bare], tmp_path / "ds")


def test_existing_output_and_tampering(dataset: Dataset, train_runs: list[Run], tmp_path: Path) -> None:
    with pytest.raises(OutputExists, match=r"dataset folder exists and is not empty$"):
        build_dataset(train_runs[:1], dataset.path)
    copy = tmp_path / "copy"
    copy.mkdir()
    for name in ("train.parquet", "val.parquet", "dataset.json"):
        (copy / name).write_bytes((dataset.path / name).read_bytes())
    data = bytearray((copy / "val.parquet").read_bytes())
    data[len(data) // 2] ^= 0xFF
    (copy / "val.parquet").write_bytes(bytes(data))
    with pytest.raises(SchemaError, match=r"val\.parquet: sha256 .* does not match dataset\.json"):
        load_dataset(copy)
    with pytest.raises(SchemaError, match=r"dataset\.json is missing"):
        load_dataset(tmp_path)


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"val_fraction": 1.0}, r"val_fraction must be in \[0, 1\), got 1.0"),
        ({"block_s": 0.0}, "block_s must be > 0"),
        ({"gap_s": 1.5}, r"gap_s must be in \[0, block_s/2\)"),
        ({"features": "xyz"}, "unknown feature set 'xyz'"),
    ],
)
def test_options_are_validated(kwargs: dict[str, object], message: str) -> None:
    with pytest.raises(ConfigError, match=message):
        DatasetOptions(**kwargs)  # type: ignore[arg-type]
