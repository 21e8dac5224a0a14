"""A catalog of Runs (one row per Run, from Parquet footers only) and ``--where`` selection through DuckDB.

A row is built from the Run file's footer (its metadata and row-group statistics), never its data, so a catalog
of thousands of Runs reads a few kilobytes per file. The diagnosis summary comes from any ``results.json`` of
``rina-logs diagnose`` found under the catalogued folders, matched to the Run it names.
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import pyarrow as pa
import pyarrow.parquet as pq

from rina_logs import storage
from rina_logs.effect_names import canonical
from rina_logs.errors import ConfigError, RinaLogsError, SchemaError
from rina_logs.run import PARQUET_META_KEY, RunMeta
from rina_logs.storage import Location

SCHEMA = pa.schema([
    ("path", pa.string()), ("source_path", pa.string()), ("source_sha256", pa.string()),
    ("source_format", pa.string()), ("robot", pa.string()), ("samples", pa.int64()), ("duration_s", pa.float64()),
    ("rate_hz", pa.float64()), ("payload_label", pa.string()), ("payload_mass_kg", pa.float64()),
    ("terrain", pa.string()), ("stages", pa.list_(pa.string())), ("n_gaps", pa.int64()),
    ("gap_samples", pa.int64()), ("effects", pa.list_(pa.string())), ("diagnosis", pa.string()),
])  # fmt: skip


def _time_span_s(md: pq.FileMetaData) -> float:
    """Return last minus first ``t_ns`` (s) from the row groups' statistics; NaN where a writer kept none."""
    names = [md.schema.column(i).name for i in range(md.num_columns)]
    if "t_ns" not in names or md.num_row_groups == 0:
        return float("nan")
    col = names.index("t_ns")
    lo: int | None = None
    hi: int | None = None
    for g in range(md.num_row_groups):
        stats = md.row_group(g).column(col).statistics
        if stats is None or not stats.has_min_max:
            return float("nan")
        lo = int(stats.min) if lo is None else min(lo, int(stats.min))
        hi = int(stats.max) if hi is None else max(hi, int(stats.max))
    return float((hi or 0) - (lo or 0)) * 1e-9


def catalog_row(path: Location) -> dict[str, Any]:
    """Return the catalog row of one Run file (a path or a URL), read from its Parquet footer only."""
    try:
        with storage.opened(path) as fh:  # at a URL: ranged reads of the footer, not the whole file
            md = pq.read_metadata(fh)
    except (pa.ArrowException, OSError) as err:
        raise SchemaError(f"not a readable Parquet file: {err}", path=path) from err
    raw = (md.metadata or {}).get(PARQUET_META_KEY)
    if raw is None:
        raise SchemaError("Parquet file has no 'rina_logs' metadata: not a Run", path=path)
    meta = RunMeta.from_json(raw, path=path)
    src = meta.sources[0] if meta.sources else None
    return {
        "path": storage.key(path), "source_path": src.path if src else None,
        "source_sha256": src.sha256 if src else None,
        "source_format": src.format if src else None, "robot": meta.robot.name, "samples": md.num_rows,
        "duration_s": _time_span_s(md), "rate_hz": meta.sample_rate_hz, "payload_label": meta.payload.label,
        "payload_mass_kg": meta.payload.mass_kg, "terrain": meta.terrain, "stages": [s.name for s in meta.stages],
        "n_gaps": len(meta.gaps), "gap_samples": sum(g.missing_samples for g in meta.gaps),
        "effects": [canonical(e.name) for e in meta.effects], "diagnosis": None,
    }  # fmt: skip


def find_runs(folders: Sequence[Location]) -> list[Location]:
    """Return every ``*.parquet`` under ``folders`` (paths or URLs; files given directly are kept), skipping hidden
    folders."""
    found: list[Location] = []
    for folder in folders:
        if storage.is_dir(folder):
            found += storage.walk(folder, ".parquet")
        elif storage.exists(folder):
            found.append(folder)
        else:
            raise ConfigError("no such file or folder", path=folder)
    return found


def run_key(name: str) -> str:
    """Return the catalog's ``path`` for a Run named by a path or a URL (as a report names it)."""
    try:
        return storage.key(storage.location(name))
    except RinaLogsError:  # a URL of a protocol not available here: kept as written
        return name


def diagnosis_summaries(folders: Sequence[Location]) -> dict[str, str]:
    """Return {Run key: 'effect@target, ...' or 'none'} from the diagnose results.json under ``folders``."""
    out: dict[str, str] = {}
    for folder in folders:
        if not storage.is_dir(folder):
            continue
        for res in storage.walk(folder, "results.json"):
            if storage.name_of(res) != "results.json":
                continue
            try:
                doc = json.loads(storage.read_bytes(res))
            except (OSError, ValueError, RinaLogsError):
                continue
            for run in doc.get("runs", []) if isinstance(doc, dict) else []:
                if not isinstance(run, dict) or "run" not in run or "effects" not in run:
                    continue
                found = [f"{e.get('effect')}@{e.get('target')}" for e in run["effects"] if isinstance(e, dict)]
                out[run_key(str(run["run"]))] = ", ".join(found) or "none"
    return out


def catalog_table(rows: Sequence[dict[str, Any]]) -> pa.Table:
    """Return the rows as an Arrow table with the catalog schema."""
    return pa.Table.from_pylist(list(rows), schema=SCHEMA)


def query(table: pa.Table, where: str, *, source: str = "the catalog") -> list[str]:
    """Return the ``path`` of every row where the SQL predicate ``where`` holds (DuckDB parses and runs it)."""
    import duckdb

    sql = f"SELECT path FROM runs WHERE ({where}) ORDER BY path"
    con = duckdb.connect()
    try:
        con.register("runs", table)
        con.execute("SET enable_external_access = false")  # a predicate reads the catalog, no other file
        try:
            statements = con.extract_statements(sql)
            if len(statements) != 1:
                raise ConfigError(
                    f"selection {where!r}: must be one SQL predicate, not several statements", parameter="where"
                )
            rows = con.execute(sql).fetchall()
        except duckdb.Error as err:
            first = str(err).splitlines()[0]
            cols = ", ".join(SCHEMA.names)
            raise ConfigError(
                f"selection {where!r} over {source}: {first} (columns: {cols})", parameter="where"
            ) from None
    finally:
        con.close()
    return [str(r[0]) for r in rows]


def read_catalog(path: Location) -> pa.Table:
    """Return a catalog file's table (the file at a path or a URL)."""
    try:
        with storage.opened(path) as fh:
            return pq.read_table(fh)
    except (pa.ArrowException, OSError) as err:
        raise ConfigError(f"not a readable catalog: {err}", path=path) from None


def select_runs(runs: Sequence[Location], where: str | None, catalog: Location | None) -> list[Location]:
    """Return the Runs to process: ``runs`` (or all catalogued Runs) filtered by ``where``, in the given order.

    Runs and the catalog may be paths or URLs; a catalogued Run at a URL comes back as its URL.
    """
    if catalog is None and not runs:
        raise ConfigError("no Runs given and no catalog to select them from", parameter="catalog")
    if where is None and catalog is None:
        return list(runs)
    unreadable: list[Location] = []
    if catalog is not None:
        table = read_catalog(catalog)
        source = str(catalog)
    else:
        # no catalog: the Runs' own footers; an unreadable one is kept so that its task reports it by name
        rows = []
        for p in runs:
            try:
                rows.append(catalog_row(p))
            except (SchemaError, OSError):
                unreadable.append(p)
        table, source = catalog_table(rows), "the Runs' metadata"
    selected = set(query(table, where, source=source)) if where is not None else set(table.column("path").to_pylist())
    if not runs:
        return [p if storage.is_url(p) else Path(p) for p in sorted(selected)]
    keep = [p for p in runs if storage.key(p) in selected]
    return keep + [p for p in unreadable if p not in keep]
