"""Markdown and JSON writers for replay metrics and comparison tables (atomic, never over inputs)."""

from __future__ import annotations

import json
from collections.abc import Mapping, Sequence
from pathlib import Path

from rina_logs.files import atomic_write_bytes
from rina_logs.run import JSONValue
from rina_logs.storage import Location, write_bytes


def write_json(path: Location, data: Mapping[str, JSONValue], *, overwrite: bool) -> Location:
    """Return ``path`` after writing ``data`` there as indented JSON, atomically (see ``write_text``)."""
    text = json.dumps(data, indent=2, sort_keys=False) + "\n"
    return write_text(path, text, overwrite=overwrite)


def write_text(path: Location, text: str, *, overwrite: bool) -> Location:
    """Return ``path`` after writing ``text`` there atomically: a path, or a URL where it is put whole.

    At a URL (``rina_logs.storage``) an existing file is replaced: the caller has checked ``--force`` before.
    """
    if not isinstance(path, Path):
        write_bytes(path, text.encode())
        return path
    return atomic_write_bytes(path, text.encode(), overwrite=overwrite)


def fmt(x: object, digits: int = 3) -> str:
    """Return a number formatted for a table ('–' for missing)."""
    if x is None:
        return "–"
    if isinstance(x, float):
        return f"{x:.{digits}f}"
    return str(x)


def markdown_table(header: Sequence[str], rows: Sequence[Sequence[str]]) -> str:
    """Return a GitHub-style Markdown table."""
    lines = ["| " + " | ".join(header) + " |", "|" + "|".join("---" for _ in header) + "|"]
    lines += ["| " + " | ".join(r) + " |" for r in rows]
    return "\n".join(lines)


def open_loop_markdown(
    per_run: Mapping[str, Mapping[str, Mapping[str, JSONValue]]],
    joints: Sequence[str],
    command: str,
    params: Mapping[str, JSONValue],
) -> str:
    """Return the open-loop report: per Run, each method's residual RMSE (overall, per joint) and share removed."""
    parts = ["# Open-loop replay: residual prediction", "", f"Regenerate: `{command}`", ""]
    parts += ["Share removed = 1 − RMSE(y − ŷ)/RMSE(y): the part of the residual the compensation would have",
              "cancelled had it been applied (RMSE in N·m over all joints and samples).", ""]  # fmt: skip
    for run_name, methods in per_run.items():
        parts += [f"## {run_name}", ""]
        header = ["method", "RMSE", "share removed", *joints]
        rows = []
        for name, m in methods.items():
            pj = m["rmse_per_joint"]
            assert isinstance(pj, dict)
            rows.append([name, fmt(m["rmse"]), f"{100 * float(m['share_removed']):.1f}%",  # type: ignore[arg-type]
                         *(fmt(pj[j], 2) for j in joints)])  # fmt: skip
        parts += [markdown_table(header, rows), ""]
    parts += ["## Parameters", "", "```json", json.dumps(params, indent=2), "```", ""]
    return "\n".join(parts)
