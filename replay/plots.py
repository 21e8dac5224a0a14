"""Radar plots of per-axis tracking RMSE, as the paper's Figs. 3 (indoor) and 5 (per outdoor terrain)."""

from __future__ import annotations

import io
import math
from collections.abc import Sequence
from typing import TYPE_CHECKING

import numpy as np

from rina_logs.replay.compare import TrialResult

if TYPE_CHECKING:
    from matplotlib.figure import Figure

LIN_AXES = ("x", "y", "z")
ANG_AXES = ("roll", "pitch", "yaw")


def mean_axes(results: Sequence[TrialResult], label: str, attr: str, terrain: str | None = None) -> list[float]:
    """Return the mean per-axis RMSE of one method over conditions and seeds (optionally one terrain)."""
    rows = [getattr(r, attr) for r in results if r.label == label and (terrain is None or r.terrain == terrain)]
    rows = [v for v in rows if all(math.isfinite(x) for x in v)]
    return [float(x) for x in np.mean(rows, axis=0)] if rows else [math.nan] * 3


def radar_png(results: Sequence[TrialResult], labels: Sequence[str], groups: Sequence[str | None],
              title: str) -> bytes:  # fmt: skip
    """Return a PNG: for each group (terrain or None = all) two radars, linear (x, y, z) and angular (r, p, y)."""
    fig = radar_figure(results, labels, groups, title)
    buf = io.BytesIO()
    fig.savefig(buf, format="png")
    return buf.getvalue()


def radar_figure(results: Sequence[TrialResult], labels: Sequence[str], groups: Sequence[str | None],
                 title: str) -> Figure:  # fmt: skip
    """Return the radar figure of :func:`radar_png` (Agg backend), for callers that lay it out or test it."""
    # a bare Figure on an Agg canvas: pyplot's global backend stays what the caller chose
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure
    from matplotlib.ticker import MaxNLocator

    fig = Figure(figsize=(8, 3.8 * len(groups) + 0.8), dpi=100)
    FigureCanvasAgg(fig)
    axes = fig.subplots(len(groups), 2, subplot_kw={"projection": "polar"}, squeeze=False)
    angles = np.linspace(0, 2 * np.pi, 3, endpoint=False)
    closed = np.concatenate([angles, angles[:1]])
    for row, group in enumerate(groups):
        for col, (attr, names, unit) in enumerate((("linear_axes", LIN_AXES, "m/s"),
                                                    ("angular_axes", ANG_AXES, "rad/s"))):  # fmt: skip
            ax = axes[row][col]
            for lab in labels:
                vals = mean_axes(results, lab, attr, group)
                ax.plot(closed, [*vals, vals[0]], marker="o", label=lab)
                ax.fill(closed, [*vals, vals[0]], alpha=0.08)
            ax.set_xticks(angles)
            ax.set_xticklabels(names)
            # three radial rings, labelled between two spokes, so their labels neither crowd nor cross a line
            ax.yaxis.set_major_locator(MaxNLocator(3, min_n_ticks=2))
            ax.yaxis.set_major_formatter(lambda v, _pos: f"{v:.3g}")
            ax.set_rlabel_position(60)
            ax.tick_params(axis="y", labelsize=7, colors="0.35")
            kind = "linear" if col == 0 else "angular"
            ax.set_title(f"{group or 'all conditions'}: {kind} velocity RMSE ({unit})", fontsize=9, pad=14)
    # one legend for all panels, under them: inside a panel's corner it covered the right-hand title
    handles, names_ = axes[0][0].get_legend_handles_labels()
    fig.suptitle(title)
    fig.tight_layout(rect=(0.0, 0.07, 1.0, 1.0))
    fig.legend(handles, names_, loc="lower center", ncol=min(len(labels), 6), fontsize=8, frameon=False)
    return fig
