"""CSV logs: the Run's own column names, or any layout through a topic map with a ``[csv]`` table.

With no ``[csv]`` table the file must use Run column names (``t_ns``, ``q_FR_hip``, …), as
``write_log`` writes. With one, each group names its columns by header name, by index
(headerless files), or by prefix (``field.position`` -> ``field.position0`` …, the
``rostopic echo -p`` layout, whose ``%time`` is in ns). A first line ``# rina_logs: {json}``
carries the same metadata as a bag's ``/rina_logs/metadata`` topic.
"""

from __future__ import annotations

import csv
import json
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from rina_logs.errors import ConfigError, CorruptLog, MissingField
from rina_logs.importers.base import Extracted, FloatArray, LogSummary, Series, SpilledGroup, TopicSummary
from rina_logs.importers.topicmap import GROUPS, CsvSpec, TopicMap, TopicSpec
from rina_logs.run import COLUMN_GROUPS, JOINT_NAMES, JSONValue

META_PREFIX = "# rina_logs:"
_UNIT_NS = {"s": 1e9, "ms": 1e6, "us": 1e3, "ns": 1.0}


def _read(path: Path, spec: CsvSpec | None) -> tuple[pd.DataFrame, dict[str, JSONValue] | None]:
    """Return the table and the metadata comment (if any)."""
    try:
        with open(path, encoding="utf-8-sig") as fh:  # -sig: a byte-order mark (Excel's UTF-8 CSV) is not data
            first = fh.readline(MAX_LINE)
    except UnicodeDecodeError as err:
        raise CorruptLog(f"CSV is not UTF-8 text (byte {err.start} of its first line)", path=path) from err
    except OSError as err:
        raise CorruptLog(f"cannot read CSV: {err.strerror or err}", path=path) from err
    meta: dict[str, JSONValue] | None = None
    skip = 0
    if first.startswith(META_PREFIX):
        skip = 1
        try:
            value = json.loads(first[len(META_PREFIX) :])
        except json.JSONDecodeError as err:
            raise CorruptLog(f"metadata line '{META_PREFIX} …' is not JSON: {err}", path=path) from err
        if not isinstance(value, dict):
            raise CorruptLog("metadata line must hold one JSON object", path=path)
        meta = value
    header = spec.header if spec is not None else True
    sep = spec.delimiter if spec is not None else ","
    width = _check_fields(path, sep, skip, header)
    try:
        df = pd.read_csv(
            path,
            skiprows=skip,
            header=0 if header else None,
            sep=sep,
            engine="c",
            encoding="utf-8-sig",
            on_bad_lines="error",
            index_col=False,  # never take a first column as the index because some row has one field more
        )
    except (pd.errors.ParserError, pd.errors.EmptyDataError, UnicodeDecodeError, csv.Error, ValueError,
            OverflowError, MemoryError) as err:  # fmt: skip
        raise CorruptLog(f"cannot parse CSV: {(str(err).splitlines() or [type(err).__name__])[0]}", path=path) from err
    if df.empty:
        raise CorruptLog("CSV has no data rows", path=path)
    if width is not None and len(df.columns) != width:
        raise CorruptLog(f"CSV has {len(df.columns)} columns after parsing, its header line {width}", path=path)
    _check_last_row(path, sep, len(df.columns))
    return df, meta


MAX_LINE = 1 << 20  # characters of the first line looked at (metadata comment or header)


def _check_fields(path: Path, sep: str, skip: int, header: bool) -> int | None:
    """Return the header's field count after checking every line has as many fields (and no name repeats).

    pandas would take a row with one field more as a sign that the first column is an index, and import
    the file as one sample; a row with one field less becomes NaNs. Both are refused naming the line.
    Lines with quotes are left to the csv parser (fields may hold the delimiter).
    """
    with open(path, "rb") as fh:
        raw = fh.read()
    text = raw.decode("utf-8-sig", errors="replace")
    lines = text.splitlines()
    body = lines[skip:]
    while body and not body[-1].strip():
        body.pop()
    if not body:
        return None
    first = next(csv.reader([body[0]], delimiter=sep))
    width = len(first)
    if header:
        if width == 1:
            guess = next((d for d in (";", "\t", "|", ",") if d != sep and d in body[0]), None)
            if guess is not None:
                raise CorruptLog(f"header line {skip + 1} has one column; its delimiter looks like {guess!r}, "
                                 f"not {sep!r} (a topic map's [csv] delimiter sets it)", path=path)  # fmt: skip
        seen: set[str] = set()
        for name in first:
            if name in seen:
                raise CorruptLog(f"header line {skip + 1} names column {name!r} twice", path=path)
            seen.add(name)
    if any('"' in ln for ln in body):
        return width
    counts = np.fromiter((ln.count(sep) + 1 for ln in body), dtype=np.int64, count=len(body))
    blank = np.fromiter((not ln.strip() for ln in body), dtype=bool, count=len(body))
    bad = np.flatnonzero((counts != width) & ~blank)
    if bad.size and bad[0] != len(body) - 1:  # the last line short: a cut file, said by _check_last_row
        i = int(bad[0])
        raise CorruptLog(f"line {skip + i + 1} has {counts[i]} fields, the header {width}", path=path)
    if bad.size and counts[bad[0]] > width:
        raise CorruptLog(f"line {skip + int(bad[0]) + 1} has {counts[bad[0]]} fields, the header {width}", path=path)
    return width


def _check_last_row(path: Path, sep: str, width: int) -> None:
    """Raise if the last line has fewer fields than the header: the file was cut inside a row."""
    with open(path, "rb") as fh:
        fh.seek(0, 2)
        size = fh.tell()
        fh.seek(max(0, size - 65536))
        tail = fh.read().decode("utf-8", errors="replace").rstrip("\r\n").rsplit("\n", 1)[-1]
    fields = len(next(csv.reader([tail], delimiter=sep)))
    if fields != width:
        raise CorruptLog(f"last row has {fields} fields, the header {width}: the file is truncated", path=path)


def _numeric(df: pd.DataFrame, cols: list[Any], path: Path) -> np.ndarray:
    block = df[cols]
    for c in cols:
        if block[c].dtype.kind not in "fiub":
            values = pd.to_numeric(block[c], errors="coerce")
            bad = np.flatnonzero(values.isna() & block[c].notna())
            if bad.size:
                raise CorruptLog(
                    f"column {c!r}: value {block[c].iloc[bad[0]]!r} at data row {bad[0] + 1} is not a number", path=path
                )
    return np.asarray(block.apply(pd.to_numeric, errors="coerce").to_numpy(dtype=np.float64), dtype=np.float64)


def _column(df: pd.DataFrame, name: str, path: Path) -> Any:
    if name in df.columns:
        return name
    if name.isdigit() and int(name) < len(df.columns):
        return df.columns[int(name)]
    have = [str(c) for c in df.columns]
    raise MissingField(f"CSV has no column {name!r}; it has {have[:24]}{' …' if len(have) > 24 else ''}", path=path)


def _prefixed(df: pd.DataFrame, prefix: str, path: Path) -> list[Any]:
    cols: list[Any] = []
    while f"{prefix}{len(cols)}" in df.columns:
        cols.append(f"{prefix}{len(cols)}")
    if not cols:
        _column(df, prefix, path)  # raises MissingField naming what the file has
    return cols


def _group_array(df: pd.DataFrame, spec: TopicSpec, group: str, path: Path, perm: np.ndarray | None) -> np.ndarray:
    value = spec.fields[group]
    width = GROUPS[group]
    if isinstance(value, list):
        cols = [_column(df, v, path) for v in value]
    elif value in df.columns and width == 1:
        cols = [value]
    else:
        cols = _prefixed(df, value, path)
    twice = next((c for i, c in enumerate(cols) if c in cols[:i]), None)
    if twice is not None:  # by name and by index, or a name listed twice: one column cannot feed two
        raise ConfigError(f"topic map field {group!r} reads CSV column {twice!r} twice", path=path)
    arr = _numeric(df, cols, path)
    if width is None:
        if perm is not None:
            if arr.shape[1] < perm.max() + 1:
                raise MissingField(
                    f"CSV field {value!r} has {arr.shape[1]} columns for {len(perm)} joint names", path=path
                )
            return arr[:, perm]
        order = spec.joints or list(JOINT_NAMES)
        return arr[:, [order.index(j) for j in JOINT_NAMES]]
    if arr.shape[1] != width:
        raise MissingField(
            f"CSV field {value!r} gives {arr.shape[1]} columns; group {group!r} needs {width}", path=path
        )
    return arr


def _joint_perm(df: pd.DataFrame, spec: TopicSpec, path: Path) -> np.ndarray | None:
    if spec.names is None:
        return None
    cols = _prefixed(df, spec.names, path)
    names = df[cols].astype(str)
    first = names.iloc[0].tolist()
    changed = np.flatnonzero((names != names.iloc[0]).any(axis=1).to_numpy())
    if changed.size:
        raise CorruptLog(f"joint order in {spec.names!r} columns changes at data row {changed[0] + 1}", path=path)
    short = [n.removesuffix("_joint") for n in first]
    missing = [j for j in JOINT_NAMES if j not in short]
    if missing:
        raise MissingField(f"CSV joint names {first} lack {missing}", path=path)
    return np.array([short.index(j) for j in JOINT_NAMES])


def run_columns_map(df: pd.DataFrame, path: Path | None = None) -> TopicMap:
    """Return the topic map that reads a CSV already in Run column names (every complete group it has)."""
    fields: dict[str, str | list[str]] = {}
    for g in COLUMN_GROUPS:
        cols = g.columns()
        if all(c in df.columns for c in cols):
            fields[g.prefix] = cols
    if "q" not in fields:
        have = [str(c) for c in df.columns][:24]
        raise MissingField(
            f"CSV has no Run joint columns q_FR_hip … q_RL_calf and no topic map was given; it has {have}",
            path=path,
        )
    time = "t_ns" if "t_ns" in df.columns else "t"
    spec = TopicSpec(label="csv", topic="", fields=fields, stamp="log")
    return TopicMap(name="run-columns", clock="csv", topics=[spec], csv=CsvSpec(time=time,
                    time_unit="ns" if time == "t_ns" else "s"))  # fmt: skip


class CsvReader:
    """Reader for CSV files."""

    name = "csv"

    def summarize(self, path: Path) -> LogSummary:
        """Return the CSV as one table: its column count, rows, and time span when a time column is found."""
        df, meta = _read(path, None)
        t = None
        for name, unit in (("t_ns", "ns"), ("%time", "ns"), ("t", "s")):
            if name in df.columns:
                t = self._time(df, CsvSpec(time=name, time_unit=unit), path)
                break
        notes = [
            f"{len(df.columns)} columns: {', '.join(str(c) for c in df.columns[:12])}"
            f"{' …' if len(df.columns) > 12 else ''}"
        ]
        if meta is not None:
            text = json.dumps(meta, sort_keys=True)
            notes.append(f"metadata: {text[:300]}{' …' if len(text) > 300 else ''}")
        ts = TopicSummary(
            topic="(csv rows)",
            msgtype="csv",
            count=len(df),
            encoding="csv",
            first_ns=int(t[0]) if t is not None else None,
            last_ns=int(t[-1]) if t is not None else None,
        )
        return LogSummary(path=path, format="csv", topics=[ts], start_ns=ts.first_ns, end_ns=ts.last_ns, notes=notes)

    @staticmethod
    def _time(df: pd.DataFrame, spec: CsvSpec, path: Path) -> np.ndarray:
        col = _column(df, str(spec.time), path)
        raw = df[col]
        if raw.dtype.kind in "iu" and spec.time_unit == "ns":
            return np.asarray(raw.to_numpy(dtype=np.int64), dtype=np.int64)
        values = _numeric(df, [col], path)[:, 0]
        if not np.all(np.isfinite(values)):
            row = int(np.flatnonzero(~np.isfinite(values))[0])
            raise CorruptLog(f"time column {col!r} is empty or not finite at data row {row + 1}", path=path)
        return np.rint(values * _UNIT_NS[spec.time_unit]).astype(np.int64)

    def extract(self, path: Path, tmap: TopicMap, *, spill: Path | None = None) -> Extracted:
        """Return the arrays the map asks for (a map without ``[csv]`` means Run column names).

        A CSV is read whole with pandas (``spill`` is accepted and unused): CSV logs are small next to bags,
        and the Run it gives is still aligned and written a window at a time by ``rina-logs import``.
        """
        df, meta = _read(path, tmap.csv)
        if tmap.csv is None:
            tmap = run_columns_map(df, path)
        assert tmap.csv is not None
        t = self._time(df, tmap.csv, path)
        series: dict[str, Series] = {}
        for spec in tmap.topics:
            perm = _joint_perm(df, spec, path)
            groups: dict[str, FloatArray | SpilledGroup] = {
                g: _group_array(df, spec, g, path, perm) * spec.scale.get(g, 1.0) for g in spec.fields
            }
            series[spec.label] = Series(label=spec.label, topic=spec.topic or "csv", t_ns=t, groups=groups)
        ts = TopicSummary(topic="csv", msgtype="csv", count=len(df), encoding="csv")
        summary = LogSummary(path=path, format="csv", topics=[ts])
        return Extracted(series=series, metadata=meta, summary=summary, topic_map=tmap)


CSV_READER = CsvReader()
