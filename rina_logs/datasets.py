"""Residual datasets: (x, y, condition) rows from residual Runs, split by time blocks, stored as Parquet.

A dataset is a folder: ``train.parquet`` and ``val.parquet`` (columns ``run``, ``t``, ``condition``,
``x_<feature>``…, ``y_<joint>``…) plus ``dataset.json`` (features, conditions, normalisation statistics,
robot, source hashes, split parameters). One condition per declared payload label; a Run whose payload is
undeclared is refused. The split assigns whole time blocks of each Run to train or validation and drops the
samples within ``gap_s`` of a block boundary where the split changes, so neighbouring (correlated) samples
never straddle it.
"""

from __future__ import annotations

import dataclasses
import hashlib
import io
import json
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
import pyarrow as pa
import pyarrow.parquet as pq

from rina_logs._version import __version__
from rina_logs.errors import ConfigError, MissingField, OutputExists, SchemaError
from rina_logs.features import build_features, feature_sources, feature_spec
from rina_logs.files import atomic_write_bytes, sha256_file
from rina_logs.run import FloatArray, Run, check_json_fields, read_run

__all__ = ["Dataset", "DatasetMeta", "DatasetOptions", "build_dataset", "build_features", "load_dataset"]

DATASET_FORMAT = 1
SPLITS: tuple[str, ...] = ("train", "val")
STD_FLOOR = 1e-3  # a near-constant feature (e.g. gravity z) must not blow up off-distribution inputs


@dataclass(frozen=True)
class DatasetOptions:
    """How to build a dataset: feature set and time-block split."""

    features: str = "paper"
    val_fraction: float = 0.2
    block_s: float = 2.0
    gap_s: float = 0.1
    seed: int = 0

    def __post_init__(self) -> None:
        feature_spec(self.features)
        if not 0.0 <= self.val_fraction < 1.0:
            raise ConfigError(f"val_fraction must be in [0, 1), got {self.val_fraction}")
        if not self.block_s > 0.0:
            raise ConfigError(f"block_s must be > 0, got {self.block_s}")
        if not 0.0 <= self.gap_s < self.block_s / 2:
            raise ConfigError(f"gap_s must be in [0, block_s/2), got {self.gap_s}")


@dataclass
class DatasetMeta:
    """What ``dataset.json`` holds."""

    features: str
    feature_names: list[str]
    joints: list[str]
    conditions: list[str]
    condition_info: dict[str, dict[str, Any]]
    runs: list[dict[str, Any]]
    robot: dict[str, Any]
    normalisation: dict[str, list[float]]  # x_mean, x_std, y_mean, y_std (train split)
    split: dict[str, Any]
    files: dict[str, str] = field(default_factory=dict)  # parquet name -> sha256
    dataset_hash: str = ""
    format: int = DATASET_FORMAT
    version: str = __version__


def recorded_twin_version(run: Run) -> str | None:
    """Return the twin code version that recorded ``run`` (a twin log or a closed-loop recording), None for others."""
    for stage in run.meta.stages:
        value = stage.params.get("twin_version")
        if isinstance(value, str):
            return value
    return None


@dataclass
class Dataset:
    """A loaded dataset: metadata plus the train and validation tables."""

    path: Path
    meta: DatasetMeta
    tables: dict[str, pd.DataFrame]

    @property
    def x_columns(self) -> list[str]:
        """Return the feature column names (``x_<feature>``)."""
        return [f"x_{n}" for n in self.meta.feature_names]

    @property
    def y_columns(self) -> list[str]:
        """Return the residual column names (``y_<joint>``)."""
        return [f"y_{j}" for j in self.meta.joints]

    def rows(self, split: str = "train") -> pd.DataFrame:
        """Return the rows of one split ('train', 'val') or of both ('all', in time order per run)."""
        if split == "all":
            both = pd.concat([self.tables["train"], self.tables["val"]], ignore_index=True)
            return both.sort_values(["run", "t"], kind="stable").reset_index(drop=True)
        if split not in self.tables:
            raise ConfigError(f"unknown split {split!r}; use train, val or all")
        return self.tables[split]

    def arrays(self, split: str = "train") -> tuple[FloatArray, FloatArray, np.ndarray]:
        """Return (X raw (N, d), Y (N, 12), condition index (N,)) of a split."""
        df = self.rows(split)
        return (
            df[self.x_columns].to_numpy(np.float64),
            df[self.y_columns].to_numpy(np.float64),
            df["condition"].to_numpy(np.int64),
        )


def split_mask(t: FloatArray, options: DatasetOptions, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """Return boolean (train, val) masks over samples at times ``t`` (s) from whole time blocks.

    A Run with too few blocks to come within half of ``val_fraction`` (a 3.8 s Run in 2 s blocks can only
    split 50/50, not 20 %) gets one validation stretch of ``val_fraction`` of its length instead
    (see :func:`_short_split`).
    """
    block = np.floor((t - t[0]) / options.block_s).astype(np.int64)
    n_blocks = int(block[-1]) + 1
    is_val = np.zeros(n_blocks, dtype=bool)
    if options.val_fraction > 0 and n_blocks >= 2:
        n_val = min(n_blocks - 1, max(1, round(options.val_fraction * n_blocks)))
        if abs(n_val / n_blocks - options.val_fraction) > options.val_fraction / 2:
            return _short_split(t, options, seed)
        is_val[np.random.default_rng(seed).choice(n_blocks, n_val, replace=False)] = True
    val = is_val[block]
    keep = np.ones(len(t), dtype=bool)
    if options.gap_s > 0:
        change = np.flatnonzero(np.diff(is_val.astype(np.int8)) != 0) + 1  # first block after a split change
        for b in change:
            edge = t[0] + b * options.block_s
            keep &= np.abs(t - edge) >= options.gap_s
    return keep & ~val, keep & val


def _short_split(t: FloatArray, options: DatasetOptions, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """Return (train, val) masks with one validation stretch of ``val_fraction`` of the Run at a seeded place."""
    span = float(t[-1] - t[0])
    length = options.val_fraction * span
    start = float(t[0]) + float(np.random.default_rng(seed).uniform(0.0, span - length))
    val = (t >= start) & (t < start + length)
    gap = min(options.gap_s, length / 4)  # the guard around the stretch must not swallow it
    keep = (np.abs(t - start) >= gap) & (np.abs(t - (start + length)) >= gap)
    return keep & ~val, keep & val


def run_rows(run: Run, index: int, options: DatasetOptions) -> dict[str, pd.DataFrame]:
    """Return one Run's (train, val) rows: columns ``run``, ``t``, ``x_<feature>``…, ``y_<joint>``… (no condition).

    The split's seed is ``options.seed`` and the Run's ``index`` in the dataset (its place among the inputs,
    whoever builds it), so a dataset is the same however its Runs' rows were made.
    """
    x = build_features(run, options.features)
    if not run.has("res"):
        raise MissingField("Run has no residual columns res_*; run `rina-logs estimate` on it first", path=run.path)
    y = run.array("res")
    if not np.isfinite(y).all():
        i = int(np.flatnonzero(~np.isfinite(y).all(axis=1))[0])
        raise MissingField(f"residual res_* is not finite at row {i}", path=run.path)
    names = feature_spec(options.features).names(run.joints)
    cols: dict[str, Any] = {"run": np.full(len(run), index, np.int32), "t": run.t}
    cols.update({f"x_{n}": x[:, i] for i, n in enumerate(names)})
    cols.update({f"y_{j}": y[:, i] for i, j in enumerate(run.joints)})
    frame = pd.DataFrame(cols)
    train, val = split_mask(run.t, options, options.seed + 7919 * index)
    return {"train": frame[train], "val": frame[val]}


def run_record(run: Run, rows: dict[str, pd.DataFrame], options: DatasetOptions) -> dict[str, Any]:
    """Return the Run's entry of ``dataset.json``'s ``runs`` (path, sha256, condition, sample counts, sources)."""
    return {
        "path": str(run.path) if run.path else "", "sha256": sha256_file(run.path) if run.path else "",
        "condition": run.meta.payload.label, "samples": len(run), "seconds": float(run.t[-1]),
        "train": len(rows["train"]), "val": len(rows["val"]), "sources": feature_sources(run, options.features),
        **({"twin_version": v} if (v := recorded_twin_version(run)) else {}),
    }  # fmt: skip


def check_declared(run: Run) -> None:
    """Raise ConfigError when the Run's payload is undeclared (it cannot be a training condition)."""
    if not run.meta.payload.declared:
        raise ConfigError(
            "payload is undeclared: a training condition needs a payload label, declared at import",
            path=run.path,
            parameter="payload",
        )


@dataclass(frozen=True)
class RunPart:
    """What a dataset needs of one Run: its rows, its dataset.json entry and the facts checked across Runs."""

    rows: dict[str, pd.DataFrame]
    record: dict[str, Any]
    mass_kg: float | None
    offset_m: list[float] | None
    joints: list[str]
    robot: dict[str, Any]


def run_part(run: Run, index: int, options: DatasetOptions) -> RunPart:
    """Return the part of the dataset that comes from ``run`` alone."""
    check_declared(run)
    rows = run_rows(run, index, options)
    rob = run.meta.robot
    return RunPart(rows, run_record(run, rows, options), run.meta.payload.mass_kg, _listed(run.meta.payload.offset_m),
                   list(run.joints), {"name": rob.name, "model_sha256": rob.model_sha256,
                                      "joint_names": list(rob.joint_names)})  # fmt: skip


def _listed(values: Sequence[float] | None) -> list[float] | None:
    return None if values is None else list(values)


def _check_parts(parts: Sequence[RunPart]) -> dict[str, Any]:
    first = parts[0]
    for part in parts:
        where = part.record["path"] or None
        if part.joints != first.joints:
            raise SchemaError(f"joint names {part.joints} differ from {first.joints} of {first.record['path']}",
                              path=where)  # fmt: skip
        a, b = part.robot, first.robot
        if (a["name"], a["model_sha256"]) != (b["name"], b["model_sha256"]):
            raise ConfigError(
                f"robot {a['name']!r} (sha256 {a['model_sha256'][:12]}) differs from {b['name']!r} "
                f"(sha256 {b['model_sha256'][:12]}) of {first.record['path']}",
                path=where,
            )
    return first.robot


def _parquet_bytes(df: pd.DataFrame) -> bytes:
    buf = io.BytesIO()
    pq.write_table(pa.Table.from_pandas(df.reset_index(drop=True), preserve_index=False), buf, compression="zstd")
    return buf.getvalue()


def build_dataset(
    runs: Sequence[Run], out: str | Path, options: DatasetOptions | None = None, *, overwrite: bool = False
) -> Dataset:
    """Build the dataset of ``runs`` into folder ``out`` and return it loaded."""
    options = options or DatasetOptions()
    if not runs:
        raise ConfigError("no Runs given")
    target = Path(out)
    if target.exists() and any(target.iterdir()) and not overwrite:
        raise OutputExists("dataset folder exists and is not empty", path=target)
    for run in runs:
        check_declared(run)
    return assemble_dataset([run_part(run, i, options) for i, run in enumerate(runs)], target, options)


def assemble_dataset(parts: Sequence[RunPart], target: Path, options: DatasetOptions) -> Dataset:
    """Return the dataset written into ``target`` from its Runs' parts (in dataset order): the part across Runs.

    Conditions (sorted payload labels), normalisation statistics of the train split, files and hashes.
    """
    if not parts:
        raise ConfigError("no Runs given")
    robot = _check_parts(parts)
    conditions = sorted({p.record["condition"] for p in parts})
    tables_parts: dict[str, list[pd.DataFrame]] = {s: [] for s in SPLITS}
    cond_info: dict[str, dict[str, Any]] = {}
    for part in parts:
        label = part.record["condition"]
        for s in SPLITS:
            rows = part.rows[s].copy()
            rows.insert(2, "condition", np.full(len(rows), conditions.index(label), np.int16))
            tables_parts[s].append(rows)
        info = cond_info.setdefault(
            label, {"mass_kg": part.mass_kg, "offset_m": part.offset_m, "runs": 0, "train": 0, "val": 0, "seconds": 0.0}
        )
        info["runs"] += 1
        info["train"] += part.record["train"]
        info["val"] += part.record["val"]
        info["seconds"] += part.record["seconds"]
    tables = {s: pd.concat(tables_parts[s], ignore_index=True) for s in SPLITS}
    joints = parts[0].joints
    names = feature_spec(options.features).names(joints)
    if len(tables["train"]) < 2:
        raise ConfigError(f"the train split has {len(tables['train'])} samples; give longer Runs or a smaller block_s")
    x = tables["train"][[f"x_{n}" for n in names]].to_numpy(np.float64)
    y = tables["train"][[f"y_{j}" for j in joints]].to_numpy(np.float64)
    norm = {
        "x_mean": x.mean(0).tolist(),
        "x_std": np.maximum(x.std(0), STD_FLOOR).tolist(),
        "y_mean": y.mean(0).tolist(),
        "y_std": np.maximum(y.std(0), STD_FLOOR).tolist(),
    }
    blobs = {f"{s}.parquet": _parquet_bytes(tables[s]) for s in SPLITS}
    files = {name: hashlib.sha256(b).hexdigest() for name, b in blobs.items()}
    meta = DatasetMeta(
        features=options.features,
        feature_names=names,
        joints=list(joints),
        conditions=conditions,
        condition_info=cond_info,
        runs=[p.record for p in parts],
        robot=robot,
        normalisation=norm,
        split=dataclasses.asdict(options),
        files=files,
        dataset_hash=hashlib.sha256("".join(files[k] for k in sorted(files)).encode()).hexdigest(),
    )
    inputs = [p.record["path"] for p in parts if p.record["path"]]
    for name, blob in blobs.items():
        atomic_write_bytes(target / name, blob, inputs=inputs)
    atomic_write_bytes(target / "dataset.json", json.dumps(dataclasses.asdict(meta), indent=1).encode(), inputs=inputs)
    return Dataset(path=target, meta=meta, tables=tables)


def build_dataset_from_paths(
    paths: Sequence[str | Path], out: str | Path, options: DatasetOptions | None = None, *, overwrite: bool = False
) -> Dataset:
    """Read residual Runs from ``paths`` and build their dataset into ``out``."""
    return build_dataset([read_run(p) for p in paths], out, options, overwrite=overwrite)


def load_dataset(path: str | Path) -> Dataset:
    """Return the dataset in folder ``path``, its Parquet files checked against the hashes in dataset.json."""
    root = Path(path)
    meta_path = root / "dataset.json"
    if not meta_path.is_file():
        raise SchemaError("not a dataset folder: dataset.json is missing", path=root)
    try:
        raw = json.loads(meta_path.read_text(encoding="utf-8"))
        check_json_fields(DatasetMeta, raw, "dataset.json", meta_path)  # every value of its declared type
        meta = DatasetMeta(**raw)
    except (ValueError, TypeError, RecursionError, OSError) as err:  # JSON, UTF-8, keys
        first = (str(err).splitlines() or [type(err).__name__])[0]
        raise SchemaError(f"dataset.json is not a valid dataset description: {first}", path=meta_path) from err
    if meta.format > DATASET_FORMAT:
        raise SchemaError(
            f"dataset format {meta.format} is newer than this rina-logs ({DATASET_FORMAT})", path=meta_path
        )
    tables: dict[str, pd.DataFrame] = {}
    for s in SPLITS:
        file = root / f"{s}.parquet"
        if not file.is_file():
            raise SchemaError(f"dataset split file {file.name} is missing", path=root)
        digest = sha256_file(file)
        if meta.files.get(file.name) != digest:
            raise SchemaError(f"sha256 {digest[:12]} does not match dataset.json; the file was changed", path=file)
        try:
            tables[s] = pq.read_table(file).to_pandas()
        except (pa.ArrowException, OSError, ValueError, KeyError, TypeError) as err:
            raise SchemaError(f"not a readable Parquet file: {err}", path=file) from err
    return Dataset(path=root, meta=meta, tables=tables)
