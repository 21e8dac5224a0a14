"""The demo's report.md: what was found first, then before/after, where to look, and the steps that ran.

Every figure is read from the files the demo's steps wrote (``diagnose/results.json``, ``compare/results.json``,
the Runs); nothing here knows what the sample logs contain. Links and images are written relative to the
report's folder, and sub-reports are linked, not pasted: a pasted head of a Markdown file cut its HTML blocks
in half and broke its relative image paths.
"""

from __future__ import annotations

import json
import math
import shlex
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any, Protocol

from rina_logs.effect_names import canonical
from rina_logs.errors import RinaLogsError
from rina_logs.files import atomic_write_bytes
from rina_logs.run import read_run


class StepLine(Protocol):
    """What the steps table needs of a demo step: title, command line, seconds, exit code."""

    title: str
    argv: list[str]
    seconds: float
    code: int


def _load_json(path: Path) -> dict[str, Any] | None:
    """Return the JSON object in ``path``, or None when the step did not write it (or wrote something else)."""
    try:
        data = json.loads(path.read_text())
    except (OSError, ValueError):
        return None
    return data if isinstance(data, dict) else None


def _pm(value: float, err: float | None, unit: str) -> str:
    """Return 'value ± err unit' with the digits the uncertainty supports ('(fixed)' when it is zero)."""
    unit = unit.replace("*", "·")
    if err is None or not math.isfinite(err):
        return f"{value:.3g} {unit}"
    if err <= 1e-12 * max(1.0, abs(value)):
        return f"{value:.3g} {unit} (fixed)"
    digits = max(0, min(6, 1 - math.floor(math.log10(err))))
    return f"{value:.{digits}f} ± {err:.{digits}f} {unit}"


def effect_text(effect: Mapping[str, Any]) -> str:
    """Return one effect of a diagnosis as 'name on target: p = v ± e unit, …'."""
    units = effect.get("units", {})
    stderr = effect.get("stderr", {})
    params = ", ".join(
        f"{name} = {_pm(float(v), None if stderr.get(name) is None else float(stderr[name]), str(units.get(name, '')))}"
        for name, v in effect.get("params", {}).items()
    )
    return f"**{effect.get('effect', '?')}** on {effect.get('target', '?')}: {params}"


def _link(out: Path, rel: str) -> str:
    """Return a Markdown link to ``out/rel`` when the file exists, else its name marked as not written."""
    return f"[`{rel}`]({rel})" if (out / rel).exists() else f"`{rel}` (not written)"


def _change(before: float, after: float) -> str:
    return f"{before:.3f} → {after:.3f} N·m ({100 * (after - before) / before:+.0f} %)" if before > 0 else "–"


def findings(out: Path) -> list[str]:
    """Return the report's opening lines: each diagnosed effect with its fit, before/after, and the truth if known."""
    diag = _load_json(out / "diagnose" / "results.json")
    if diag is None:
        return ["The diagnosis step wrote no `diagnose/results.json`, so there is no finding to report; see the "
                "steps table below."]  # fmt: skip
    lines: list[str] = []
    quiet: list[str] = []
    for entry in diag.get("runs", []):
        run = Path(str(entry.get("run", "?")))
        effects = entry.get("effects", []) if entry.get("significant") else []
        if not effects:
            quiet.append(f"`{run.stem}`")
            continue
        declared, truth = _effects_of(run if run.exists() else out / "estimated" / run.name)
        what = "; ".join(effect_text(e) for e in effects)
        note = (f" The log declares {', '.join(declared)}." if declared
                else " The log declares no such effect: its metadata leaves this out.")  # fmt: skip
        lines.append(f"- **`{run.stem}`**: {what}.{note}")
        before, after = entry.get("heldout_joint_rmse_before"), entry.get("heldout_joint_rmse_after")
        if isinstance(before, (int, float)) and isinstance(after, (int, float)):
            joints = [j for e in effects for j in e.get("joints", [])]
            rb, ra = entry.get("heldout_rmse_before", {}), entry.get("heldout_rmse_after", {})
            per = ", ".join(f"{j} {_change(float(rb[j]), float(ra[j]))}" for j in joints if j in rb and j in ra)
            lines.append(f"  Residual on held-out time, all joints: {_change(float(before), float(after))}"
                         + (f"; {per}" if per else "") + ".")  # fmt: skip
        if truth:
            lines.append(f"  Ground truth (the twin wrote it into the log's metadata, undeclared): {'; '.join(truth)}.")
        lines.append(
            f"  Files: {_link(out, f'diagnose/{run.stem}/params.json')}, the augmented model "
            f"{_link(out, f'diagnose/{run.stem}/augmented.xml')}."
        )
    if not lines:
        lines.append("- No log shows a significant effect beyond what it declares.")
    if quiet:
        lines.append(f"- No significant effect in {', '.join(quiet)} (their declared payloads explain their residual).")
    return lines


def _effects_of(run: Path) -> tuple[list[str], list[str]]:
    """Return (effects the Run declares, undeclared twin ground truth as 'name k=v, …'); a field log has neither."""
    try:
        effects = read_run(run).meta.effects
    except (RinaLogsError, OSError):  # the report must not fail because a Run moved after the demo
        return [], []
    # a log written before the twin took diagnose's names says "friction": shown as the diagnosis names it
    declared = [canonical(e.name) for e in effects if e.params.get("declared", True) and e.name != "payload"]
    truth = [canonical(e.name) + " " + ", ".join(f"{k} = {v}" for k, v in e.params.items() if k != "declared")
             for e in effects if not e.params.get("declared", True)]  # fmt: skip
    return declared, truth


def compensation_lines(out: Path) -> list[str]:
    """Return the open-loop before/after: the residual RMSE with no compensator against each method's."""
    res = _load_json(out / "compare" / "results.json")
    avg = res.get("average_rmse") if res else None
    if not isinstance(avg, dict) or "zero" not in avg:
        return ["_(the open-loop comparison wrote no `compare/results.json`)_"]
    zero = float(avg["zero"])
    rows = [f"- {name}: {_change(zero, float(v))}" for name, v in avg.items() if name != "zero"]
    return [
        f"Residual torque RMSE (N·m) averaged over the logs: uncompensated → after subtracting each "
        f"compensator's causal prediction (open loop; {_link(out, 'compare/report.md')}):",
        "",
        *rows,
    ]


def _diagnosis_table(out: Path) -> list[str]:
    diag = _load_json(out / "diagnose" / "results.json")
    if diag is None:
        return ["_(diagnose/results.json not written)_"]
    rows = ["| run | finding | held-out residual, all joints | plots |", "|---|---|---|---|"]
    for entry in diag.get("runs", []):
        stem = Path(str(entry.get("run", "?"))).stem
        effects = entry.get("effects", []) if entry.get("significant") else []
        finding = "; ".join(effect_text(e) for e in effects) if effects else "no significant effect"
        b, a = entry.get("heldout_joint_rmse_before"), entry.get("heldout_joint_rmse_after")
        change = _change(float(b), float(a)) if isinstance(b, (int, float)) and isinstance(a, (int, float)) else "–"
        plots = ", ".join(f"[{p.stem}]({p.relative_to(out).as_posix()})"
                          for p in sorted((out / "diagnose" / stem).glob("*.png")))  # fmt: skip
        rows.append(f"| {stem} | {finding} | {change} | {plots or '–'} |")
    for failure in diag.get("failures", []) or []:
        rows.append(f"| {failure} | failed | – | – |")
    return rows


def _md_table_from(path: Path) -> list[str]:
    """Return the Markdown table lines of a sub-report (its tables only: no headings, links or HTML)."""
    if not path.exists():
        return [f"_({path.name} not written)_"]
    return [line for line in path.read_text().splitlines() if line.startswith("|")]


def write_report(out: Path, steps: Sequence[StepLine], elapsed: float, samples: Path | None) -> Path:
    """Return the path of ``out/report.md`` after writing it (and ``demo.json``) from the demo's outputs."""
    rrd = out / "demo.rrd"
    lines = ["# rina-logs demo report", "", "## What was found", "", *findings(out), ""]
    lines += ["## Before and after", "", *compensation_lines(out), ""]
    lines += [
        "## Where to look",
        "",
        "- The rerun recording (timelines per leg, expected vs actual velocity, contacts, the 3D robot, the "
        f"diagnosis): `rerun {rrd.name}` from this folder, or `.venv/bin/rerun {rrd}` from where the demo ran.",
        f"- Diagnosis of every log: {_link(out, 'diagnose/report.md')} (per-joint tables, rejected candidates), "
        f"{_link(out, 'diagnose/results.json')}.",
        f"- Residual prediction per condition: {_link(out, 'evaluate/evaluation.md')}; open-loop comparison: "
        f"{_link(out, 'compare/report.md')}; Algorithm 2 replays: {_link(out, 'replay/metrics.md')}.",
        f"- Trained models and their loss curves: {_link(out, 'models/rina/loss.png')}, "
        f"{_link(out, 'models/mlp/loss.png')}.",
        f"- Regenerate everything: `rina-logs demo --out {out}` (or `make demo`); total time {elapsed:.0f} s.",
        "",
        "## Diagnosis, every log",
        "",
        *_diagnosis_table(out),
        "",
        "## Residual prediction (evaluate)",
        "",
        *_md_table_from(out / "evaluate" / "evaluation.md"),
        "",
        "## Runs",
        "",
        "| run | samples | rate Hz | payload | terrain |",
        "|---|---:|---:|---|---|",
    ]
    for path in sorted((out / "estimated").glob("*.parquet")):
        r = read_run(path)
        p = r.meta.payload
        what = p.label + (f" ({p.mass_kg:g} kg at {p.offset_m})" if p.declared and p.mass_kg is not None else "")
        lines.append(f"| {path.relative_to(out).as_posix()} | {len(r)} | {r.meta.sample_rate_hz:.0f} | {what} | "
                     f"{r.meta.terrain} |")  # fmt: skip
    lines += ["", "## Steps", "", f"Sample logs: `{samples}`.", "", "| step | command | s | exit |",
              "|---|---|---:|---:|"]  # fmt: skip
    lines += [f"| {s.title} | `rina-logs {shlex.join(s.argv)}` | {s.seconds:.1f} | {s.code} |" for s in steps]
    pngs = sorted(out.rglob("*.png"))
    if pngs:
        lines += ["", "## Plots", ""]
        for png in pngs:
            rel = png.relative_to(out).as_posix()
            lines += [f"### {rel}", "", f"![{rel}]({rel})", ""]
    summary = {"elapsed_s": round(elapsed, 1), "steps": [dict(vars(s)) for s in steps]}
    atomic_write_bytes(out / "demo.json", json.dumps(summary, indent=2).encode())
    return atomic_write_bytes(out / "report.md", ("\n".join(lines) + "\n").encode())
