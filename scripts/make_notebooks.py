"""Write notebooks/*.ipynb from the cell sources below and execute them, outputs and figures inline.

    python scripts/make_notebooks.py            # write and execute both (minutes: training and diagnosis run)
    python scripts/make_notebooks.py --no-exec  # write the sources only

The notebooks are generated so their source stays reviewable as Python. Every sentence that states a number is
printed by a code cell from the computed value (IPython Markdown); the Markdown cells state none.
tests/notebooks checks that the committed notebooks are these sources, executed, with figures embedded.
"""

from __future__ import annotations

import argparse
import os
from pathlib import Path

import nbformat
from nbformat.v4 import new_code_cell, new_markdown_cell, new_notebook

ROOT = Path(__file__).resolve().parents[1]

SETUP = """\
%matplotlib inline
import os, tempfile
from pathlib import Path
import matplotlib.pyplot as plt
import numpy as np
import pandas as pd
from IPython.display import Markdown, display
import rina_logs as rl
from rina_logs.models.threads import apply_threads
from rina_logs.run import JOINT_NAMES

apply_threads(None)  # one torch thread unless RINA_LOGS_THREADS says otherwise: stays fast on a busy machine
ROOT = Path(os.environ.get("RINA_LOGS_ROOT", Path.cwd().parent if Path.cwd().name == "notebooks" else Path.cwd()))
SAMPLES = ROOT / "sample_logs"
OUT = Path(os.environ.get("RINA_LOGS_NB_OUT") or tempfile.mkdtemp(prefix="rina-nb-"))"""

WALKTHROUGH = [
    new_markdown_cell(
        "# One field log, end to end\n\n"
        "This notebook takes one recorded log (a twin log in CSV, as a Go1 logger would write it), turns it into a "
        "canonical **Run**, reconstructs the motion, forms the torque residual **y = a_act − a_ex** and asks the "
        "diagnosis what physical effect is behind it. The log declares its payload (the mount) but not an effect "
        "the twin put into the robot: finding it is the point.\n\n"
        "Each step is one call of the Python API (`import rina_logs as rl`); the CLI runs the same functions."
    ),
    new_code_cell(SETUP),
    new_markdown_cell(
        "## Import\n`rl.import_log` maps joints by name, resamples every topic onto the joint-state clock and "
        "records gaps, drops and duplicates in the Run's metadata."
    ),
    new_code_cell(
        'raw = rl.import_log(SAMPLES / "mount_undeclared_friction.csv")\n'
        'print(len(raw), "samples at", raw.meta.sample_rate_hz, "Hz; declared payload:", raw.meta.payload.label)\n'
        'raw.table.filter(like="FR_").head()'
    ),
    new_markdown_cell(
        "## Reconstruct the motion\n`rl.estimate` runs the Kalman filter + RTS smoother for the base state, "
        "detects contacts, differentiates joint velocities and, with Pinocchio, computes **a_act** (the torque the "
        "measured motion needed) and the residual **y = a_act − a_ex** per joint."
    ),
    new_code_cell(
        "run = rl.estimate(raw)\n"
        'y = run.array("res")\n'
        'rms = pd.Series(np.sqrt(np.mean(y**2, axis=0)), index=JOINT_NAMES, name="RMS of y (N·m)")\n'
        "rms.round(3).to_frame().T"
    ),
    new_code_cell(
        "order = rms.sort_values(ascending=False)\n"
        "display(Markdown(\n"
        '    f"The largest residuals are on **{order.index[0]}** ({order.iloc[0]:.3f} N·m) and **{order.index[1]}** "\n'
        '    f"({order.iloc[1]:.3f} N·m); the smallest on {order.index[-1]} ({order.iloc[-1]:.3f} N·m). "\n'
        '    f"Front-right leg: " + ", ".join(f"{j} {rms[j]:.3f}" for j in ("FR_hip", "FR_thigh", "FR_calf")) + " N·m; "\n'
        '    f"front-left: " + ", ".join(f"{j} {rms[j]:.3f}" for j in ("FL_hip", "FL_thigh", "FL_calf")) + " N·m."\n'
        "))"
    ),
    new_markdown_cell(
        "**The figure.** Commanded and estimated forward velocity (top); the residual of the joints with the largest "
        "RMS and, for contrast, the same joints of the front-left leg (bottom)."
    ),
    new_code_cell(
        "fig, ax = plt.subplots(2, 1, figsize=(9, 6), sharex=True)\n"
        'ax[0].plot(run.t, run.table["cmd_vx"], label="commanded vx")\n'
        'ax[0].plot(run.t, run.table["est_linvel_x"], label="estimated vx (world)")\n'
        'ax[0].legend(); ax[0].set_ylabel("m/s")\n'
        "for j in (*order.index[:2], *(j.replace('FR', 'FL') for j in order.index[:2] if j.startswith('FR'))):\n"
        '    ax[1].plot(run.t, run.table[f"res_{j}"], label=f"y {j}")\n'
        'ax[1].legend(); ax[1].set_ylabel("N·m"); ax[1].set_xlabel("t (s)")\n'
        "fig.tight_layout(); plt.show()"
    ),
    new_markdown_cell(
        "## Diagnose\n`rl.diagnose` fits every effect of its registry to the contact-free residual on training time "
        "blocks, keeps what is physically plausible and explains held-out time, and reports parameters with "
        "uncertainties."
    ),
    new_code_cell(
        "d = rl.diagnose(run)\n"
        "rows_before, rows_after = d.rmse(after=False)[6:], d.rmse(after=True)[6:]  # joint rows (the first 6: base)\n"
        "before, after = float(np.sqrt(np.mean(rows_before**2))), float(np.sqrt(np.mean(rows_after**2)))\n"
        "found = d.diagnosis.found\n"
        'lines = [f"**{f.label}**: " + ", ".join(f"{k} = {v:.4f} ± {f.stderr.get(k, 0.0):.4f}" for k, v in f.params.items())\n'
        "         for f in found]\n"
        "truth = [f\"{e.name} {e.params}\" for e in run.meta.effects if not e.params.get('declared', True)]\n"
        "display(Markdown(\n"
        '    ("Found: " + "; ".join(lines) if lines else "No significant effect.")\n'
        '    + f". Held-out residual over the joints: {before:.3f} → {after:.3f} N·m ({100 * (after - before) / before:+.0f} %)."\n'
        '    + (f" The twin recorded the log with (undeclared): {\'; \'.join(truth)}." if truth else "")\n'
        "))"
    ),
]

COMPARISON = [
    new_markdown_cell(
        "# Compensators side by side\n\n"
        "Train RINA (basis network Ψ + discriminator ζ, Algorithm 1) and the MLP baseline on the centred-payload "
        "sample logs, then replay Algorithm 2 open loop on the off-centre log: M is re-fitted every K steps "
        "from the residual just observed, causally."
    ),
    new_code_cell(SETUP),
    new_code_cell(
        "runs = {p.stem: rl.estimate(rl.import_log(p)) for p in sorted(SAMPLES.iterdir()) if p.suffix in ('.mcap', '.bag', '.db3')}\n"
        "train = [runs['mount_forward'], runs['10lb_centred_yaw']]\n"
        'ds = rl.build_dataset(train, OUT / "ds", overwrite=True)\n'
        'models = [rl.train(ds, OUT / kind, kind, steps=200, overwrite=True) for kind in ("rina", "mlp")]\n'
        "print(sorted(runs))"
    ),
    new_code_cell(
        'results = rl.replay(models, runs["7.5lb-F_lateral"], laws=("ls", "kalman"))\n'
        'table = pd.DataFrame({name: {"RMSE (N·m)": float(r.metrics["rmse"]), "removed": float(r.metrics["share_removed"])}\n'
        "                      for name, r in results.items()}).T\n"
        "best = table['RMSE (N·m)'].idxmin()\n"
        "display(table.round(3))\n"
        'display(Markdown(f"Lowest residual error on the off-centre log: **{best}**, "\n'
        "                 f\"{table.loc[best, 'RMSE (N·m)']:.3f} N·m against {table.loc['zero', 'RMSE (N·m)']:.3f} \"\n"
        "                 f\"with no compensation ({100 * table.loc[best, 'removed']:.0f} % removed).\"))"
    ),
    new_markdown_cell(
        "**Reading the plot.** The measured residual y (grey) on the front-right calf, against each compensator's "
        "causal prediction ŷ."
    ),
    new_code_cell(
        "fig, ax = plt.subplots(figsize=(9, 3.5))\n"
        'truth = runs["7.5lb-F_lateral"]\n'
        'j = JOINT_NAMES.index("FR_calf")\n'
        'ax.plot(truth.t, truth.table["res_FR_calf"], color="0.6", label="y (measured)")\n'
        "for name, r in results.items():\n"
        '    if name != "zero":\n'
        "        ax.plot(truth.t, r.yhat[:, j], label=name)\n"
        'ax.set_xlabel("t (s)"); ax.set_ylabel("N·m"); ax.legend(); fig.tight_layout(); plt.show()'
    ),
]

NOTEBOOKS = {"field_log_walkthrough": WALKTHROUGH, "compensator_comparison": COMPARISON}


def build(name: str) -> nbformat.NotebookNode:
    """Return the unexecuted notebook ``name`` from the sources above."""
    return new_notebook(
        cells=NOTEBOOKS[name],
        metadata={"kernelspec": {"name": "python3", "display_name": "Python 3", "language": "python"}},
    )


def execute(nb: nbformat.NotebookNode, out_dir: Path | None = None, timeout: int = 1200) -> nbformat.NotebookNode:
    """Return ``nb`` executed top to bottom in a fresh kernel (outputs and inline figures kept)."""
    from nbclient import NotebookClient

    env = {"RINA_LOGS_ROOT": str(ROOT), "RERUN_ANALYTICS": "0"}
    if out_dir is not None:
        env["RINA_LOGS_NB_OUT"] = str(out_dir)
    old = {k: os.environ.get(k) for k in env}
    os.environ.update(env)
    os.environ.pop("MPLBACKEND", None)  # the inline backend embeds figures; Agg would only save them
    try:
        NotebookClient(
            nb, timeout=timeout, kernel_name="python3", resources={"metadata": {"path": str(ROOT / "notebooks")}}
        ).execute()
    finally:
        for k, v in old.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v
    return nb


def main() -> None:
    """Write (and unless --no-exec, execute) both notebooks."""
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--no-exec", action="store_true", help="write the sources without executing them")
    p.add_argument("names", nargs="*", default=list(NOTEBOOKS), help="notebooks to write (default: both)")
    args = p.parse_args()
    out = ROOT / "notebooks"
    out.mkdir(exist_ok=True)
    for name in args.names:
        nb = build(name)
        if not args.no_exec:
            nb = execute(nb)
        nbformat.write(nb, out / f"{name}.ipynb")
        print("wrote", out / f"{name}.ipynb")


if __name__ == "__main__":
    main()
