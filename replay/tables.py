"""The analogue of the paper's Tables I and II from trial results, as data and as Markdown."""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, cast

import numpy as np

from rina_logs.replay.compare import TrialResult
from rina_logs.replay.report import markdown_table
from rina_logs.run import JSONValue

FELL = "†"  # at least one trial in the cell fell (its RMSE covers the time before the fall)
FAILED = "✗"  # every trial in the cell failed to produce a number


def is_ood(condition: str) -> bool:
    """Return whether a payload condition is off-centre (F, L, FL): out of the training distribution."""
    return "-" in condition


@dataclass
class Cell:
    """Mean of one (condition, method) over seeds and terrains."""

    linear: float
    angular: float
    n: int
    fell: int
    failed: int
    linear_3d: float = math.nan  # RMSE of the whole (vx, vy, vz) error: the paper's b = [ṗ, Θ̇] in full
    angular_3d: float = math.nan  # RMSE of the whole (roll, pitch, yaw rate) error
    # the paper's definition: linear over x, y, z in the WORLD frame, vs the truth and vs the robot's estimate
    paper_linear: float = math.nan
    paper_angular: float = math.nan
    paper_linear_est: float = math.nan
    paper_angular_est: float = math.nan

    def mark(self) -> str:
        """Return the failure mark of the cell."""
        return FAILED if self.n == 0 else (FELL if self.fell else "")


def cells(results: Sequence[TrialResult]) -> dict[tuple[str, str], Cell]:
    """Return the (condition, method label) cells, averaging finite results over seeds and terrains."""
    out: dict[tuple[str, str], Cell] = {}
    keys = sorted({(r.condition, r.label) for r in results})
    for key in keys:
        rs = [r for r in results if (r.condition, r.label) == key]
        ok = [r for r in rs if math.isfinite(r.linear)]
        lin = float(np.mean([r.linear for r in ok])) if ok else math.nan
        ang = float(np.mean([r.angular for r in ok])) if ok else math.nan
        # per-axis RMSEs over the same samples: the RMSE of the 3-vector is the root of their squares' sum
        lin3 = float(np.mean([math.hypot(*r.linear_axes) for r in ok])) if ok else math.nan
        ang3 = float(np.mean([math.hypot(*r.angular_axes) for r in ok])) if ok else math.nan
        paper = [
            float(np.mean([float(cast(float, r.extra.get(k, math.nan))) for r in ok])) if ok else math.nan
            for k in PAPER_KEYS
        ]
        out[key] = Cell(lin, ang, len(ok), sum(r.fell for r in rs), len(rs) - len(ok), lin3, ang3, *paper)
    return out


PAPER_KEYS = ("paper_linear", "paper_angular", "paper_linear_est", "paper_angular_est")
METRICS = ("linear", "angular", "linear_3d", "angular_3d", *PAPER_KEYS)


def improvement(method: float, base: float) -> float:
    """Return the % improvement of ``method`` over ``base`` (positive = lower error)."""
    return 100.0 * (base - method) / base if base > 0 and math.isfinite(method) else math.nan


def table_data(results: Sequence[TrialResult], conditions: Sequence[str], labels: Sequence[str],
               baseline: str = "WBIC") -> dict[str, JSONValue]:  # fmt: skip
    """Return the table: per condition and method the mean linear/angular RMSE, averages and % improvement."""
    c = cells(results)
    rows: dict[str, JSONValue] = {}
    for cond in conditions:
        rows[cond] = {lab: {"linear": c[(cond, lab)].linear, "angular": c[(cond, lab)].angular,
                            "n": c[(cond, lab)].n, "fell": c[(cond, lab)].fell, "failed": c[(cond, lab)].failed}
                      for lab in labels if (cond, lab) in c}  # fmt: skip
    averages: dict[str, JSONValue] = {}
    for name, subset in (("all", list(conditions)), ("ood", [k for k in conditions if is_ood(k)])):
        avg: dict[str, JSONValue] = {}
        for lab in labels:
            vals = [c[(k, lab)] for k in subset if (k, lab) in c and c[(k, lab)].n]
            if vals:
                entry: dict[str, JSONValue] = {k: float(np.mean([getattr(v, k) for v in vals])) for k in METRICS}
                entry["conditions"] = len(vals)
                avg[lab] = entry
        if baseline in avg:
            base: Any = avg[baseline]
            v: Any
            for v in avg.values():
                for k in METRICS:
                    v[f"{k}_improvement_pct"] = improvement(float(v[k]), float(base[k]))
        averages[name] = avg
    return {"rows": rows, "averages": averages, "baseline": baseline}


def _average_rows(averages: Any, keys: Sequence[str], labels: Sequence[str], baseline: str) -> list[list[str]]:
    """Return the Avg. / OOD avg. rows and their % improvement rows for the metrics ``keys``."""
    rows: list[list[str]] = []
    for name, title in (("all", "Avg."), ("ood", "OOD avg.")):
        avg: dict[str, Any] = averages.get(name) or {}
        if not avg:
            continue
        rows.append([title] + [f"{avg[lab][k]:.3f}" if lab in avg else "–" for k in keys for lab in labels])
        rows.append([f"% Im. ({title})"] + [
            "-" if lab == baseline or lab not in avg else f"{avg[lab][f'{k}_improvement_pct']:.2f}%"
            for k in keys for lab in labels])  # fmt: skip
    return rows


def table_markdown(results: Sequence[TrialResult], conditions: Sequence[str], labels: Sequence[str],
                   baseline: str = "WBIC") -> str:  # fmt: skip
    """Return the Markdown table in the paper's layout (linear block, then angular block)."""
    c = cells(results)
    data = table_data(results, conditions, labels, baseline)
    header = ["Payload", *(f"{lab} lin (m/s)" for lab in labels), *(f"{lab} ang (rad/s)" for lab in labels)]
    rows = []
    for cond in conditions:
        row = [cond]
        for key in ("linear", "angular"):
            for lab in labels:
                cell = c.get((cond, lab))
                if cell is None:
                    row.append("–")
                elif not cell.n:
                    row.append(f"{FAILED} (fell < {1.0:g} s)" if cell.fell else FAILED)
                else:
                    row.append(f"{getattr(cell, key):.3f}{cell.mark()}")
        rows.append(row)
    averages: Any = data["averages"]
    rows += _average_rows(averages, ("linear", "angular"), labels, baseline)
    three_header = ["average", *(f"{lab} lin3 (m/s)" for lab in labels), *(f"{lab} ang3 (rad/s)" for lab in labels)]
    three = _average_rows(averages, ("linear_3d", "angular_3d"), labels, baseline)
    parts = [
        str(markdown_table(header, rows)),
        "All three axes (x, y, z / roll, pitch, yaw rate; what the paper's b = [ṗ, Θ̇] holds in full; the "
        "uncommanded axes count as errors from zero):",
        str(markdown_table(three_header, three)),
    ]
    have_paper = any(math.isfinite(cell.paper_linear) for cell in c.values())
    if have_paper:
        paper = _average_rows(averages, ("paper_linear", "paper_angular"), labels, baseline)
        est = _average_rows(averages, ("paper_linear_est", "paper_angular_est"), labels, baseline)
        parts += [
            "The paper's definition (linear x, y, z in the world frame, angular roll, pitch, yaw rates), "
            "against the truth:",
            str(markdown_table(three_header, paper)),
            "The same against the robot's own estimate (what a real robot measures itself by):",
            str(markdown_table(three_header, est)),
        ]
    return "\n\n".join(parts)
