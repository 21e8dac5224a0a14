"""Write notebooks/*.ipynb from the cell sources below (run: python scripts/make_notebooks.py).

The notebooks are generated so their source stays reviewable as Python; tests/notebooks executes them
on the shipped sample logs.
"""

from __future__ import annotations

from pathlib import Path

import nbformat
from nbformat.v4 import new_code_cell, new_markdown_cell, new_notebook

ROOT = Path(__file__).resolve().parents[1]

SETUP = """\
import json, os, tempfile
from pathlib import Path
import matplotlib
matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
import pandas as pd
from rina_logs.cli import main as rina_logs
from rina_logs.run import read_run, columns, JOINT_NAMES

ROOT = Path(os.environ.get("RINA_LOGS_ROOT", Path.cwd().parent if Path.cwd().name == "notebooks" else Path.cwd()))
SAMPLES = ROOT / "sample_logs"
OUT = Path(os.environ.get("RINA_LOGS_NB_OUT") or tempfile.mkdtemp(prefix="rina-nb-"))
print("samples:", SAMPLES, "outputs:", OUT)"""

WALKTHROUGH = [
    new_markdown_cell(
        "# One field log, end to end\n\n"
        "This notebook takes one recorded log (here a twin log in ROS 1 bag format, exactly what a Go1 "
        "would record with the `ros2-standard` topics), turns it into a canonical **Run**, reconstructs the "
        "motion, forms the torque residual **y = a_act − a_ex** and asks `diagnose` what physical effect is behind it.\n\n"
        "Every step is the same CLI command you would type; the notebook only adds plots."
    ),
    new_code_cell(SETUP),
    new_markdown_cell(
        "## 1. Import\n`rina-logs import` maps joints by name, resamples every topic onto the joint-state "
        "clock and records gaps, drops and duplicates in the Run's metadata."
    ),
    new_code_cell(
        'log = SAMPLES / "7.5lb-F_lateral.bag"\n'
        'assert rina_logs(["inspect", str(log)]) == 0\n'
        'assert rina_logs(["import", str(log), "--out", str(OUT / "runs"), "--force"]) == 0\n'
        'raw = read_run(OUT / "runs" / "7.5lb-F_lateral.parquet")\n'
        'print(len(raw), "samples at", raw.meta.sample_rate_hz, "Hz; payload:", raw.meta.payload)\n'
        'raw.table.filter(like="FR_").head()'
    ),
    new_markdown_cell(
        "## 2. Reconstruct the motion\n`rina-logs estimate` runs the Kalman filter + RTS smoother "
        "for the base state, detects contacts, differentiates joint velocities, and with Pinocchio "
        "computes **a_act** (the torque the measured motion needed, stance forces fitted to the "
        "unactuated base rows) and the residual **y = a_act − a_ex**."
    ),
    new_code_cell(
        'assert rina_logs(["estimate", str(OUT / "runs" / "7.5lb-F_lateral.parquet"), "--out", str(OUT / "est"), "--force"]) == 0\n'
        'run = read_run(OUT / "est" / "7.5lb-F_lateral.parquet")\n'
        'y = run.array("res")\n'
        'rms = pd.Series(np.sqrt(np.mean(y**2, axis=0)), index=JOINT_NAMES, name="RMS of y (N·m)")\n'
        "rms.round(3)"
    ),
    new_markdown_cell(
        "**What the figure means.** A payload forward of the trunk origin loads the front legs: the "
        "nominal model under-predicts the support torque the thigh and calf motors must give, so y on "
        "those joints is large and has a steady part. Velocity tracking (top) shows how the controller "
        "copes."
    ),
    new_code_cell(
        "fig, ax = plt.subplots(2, 1, figsize=(9, 6), sharex=True)\n"
        "t = run.t\n"
        'ax[0].plot(t, run.table["cmd_vy"], label="commanded vy")\n'
        'if "gt_linvel_y" in run.table: ax[0].plot(t, run.table["gt_linvel_y"], label="ground truth vy (world)")\n'
        'ax[0].plot(t, run.table["est_linvel_y"], label="estimated vy (world)")\n'
        'ax[0].legend(); ax[0].set_ylabel("m/s")\n'
        'for j in ("FR_thigh", "FR_calf", "RR_calf"):\n'
        '    ax[1].plot(t, run.table[f"res_{j}"], label=f"y {j}")\n'
        'ax[1].legend(); ax[1].set_ylabel("N·m"); ax[1].set_xlabel("t (s)")\n'
        'fig.tight_layout(); fig.savefig(OUT / "walkthrough_residual.png")'
    ),
    new_markdown_cell(
        "## 3. Diagnose\n`rina-logs diagnose` fits every effect of its registry to the contact-free "
        "residual r on training time blocks, keeps what is physically plausible and explains held-out "
        "time, and reports parameters with uncertainties."
    ),
    new_code_cell(
        'assert rina_logs(["diagnose", str(OUT / "est" / "7.5lb-F_lateral.parquet"), "--out", str(OUT / "diag"), "--force"]) == 0\n'
        'results = json.loads((OUT / "diag" / "results.json").read_text())\n'
        'print((OUT / "diag" / "report.md").read_text()[:3000])'
    ),
]

COMPARISON = [
    new_markdown_cell(
        "# Compensators side by side\n\n"
        "Train RINA (basis network Ψ + discriminator ζ, Algorithm 1) and the MLP baseline on the centred-payload "
        "sample logs, then replay Algorithm 2 open loop on the off-centre log: M is re-fitted every K = 5 steps "
        "from the residual just observed, causally."
    ),
    new_code_cell(SETUP),
    new_code_cell(
        'assert rina_logs(["import", str(SAMPLES), "--out", str(OUT / "runs"), "--force"]) in (0, 1)\n'
        'raws = sorted((OUT / "runs").glob("*.parquet"))\n'
        'assert rina_logs(["estimate", *map(str, raws), "--out", str(OUT / "est"), "--force"]) == 0\n'
        'est = {p.stem: p for p in sorted((OUT / "est").glob("*.parquet"))}\n'
        'train = [est["mount_forward"], est["10lb_centred_yaw"]]\n'
        'assert rina_logs(["dataset", "build", *map(str, train), "--out", str(OUT / "ds"), "--force"]) == 0\n'
        'for kind in ("rina", "mlp"):\n'
        '    assert rina_logs(["train", kind, str(OUT / "ds"), "--out", str(OUT / kind), "--steps", "200", "--force"]) == 0'
    ),
    new_code_cell(
        'assert rina_logs(["replay", str(est["7.5lb-F_lateral"]), "--model", str(OUT / "rina"), str(OUT / "mlp"),\n'
        '                  "--law", "ls", "kalman", "--out", str(OUT / "replay"), "--force"]) == 0\n'
        'print((OUT / "replay" / "metrics.md").read_text()[:2500])'
    ),
    new_markdown_cell(
        "**Reading the plot.** The measured residual y (grey) on one calf joint, against each "
        "compensator's prediction ŷ. RINA's prediction follows y after its first few adaptation "
        "windows; the MLP, trained only on centred payloads, keeps predicting the centred residual."
    ),
    new_code_cell(
        "fig, ax = plt.subplots(figsize=(9, 3.5))\n"
        'truth = read_run(est["7.5lb-F_lateral"])\n'
        'ax.plot(truth.t, truth.table["res_FR_calf"], color="0.6", label="y (measured)")\n'
        'for p in sorted((OUT / "replay").glob("*.parquet")):\n'
        "    r = read_run(p)\n"
        '    ax.plot(r.t, r.table["yhat_FR_calf"], label=p.stem.split(".", 1)[-1])\n'
        'ax.set_xlabel("t (s)"); ax.set_ylabel("N·m"); ax.legend(); fig.tight_layout()\n'
        'fig.savefig(OUT / "comparison_yhat.png")'
    ),
]


def main() -> None:
    """Write both notebooks."""
    out = ROOT / "notebooks"
    out.mkdir(exist_ok=True)
    for name, cells in (("field_log_walkthrough", WALKTHROUGH), ("compensator_comparison", COMPARISON)):
        nb = new_notebook(cells=cells, metadata={"kernelspec": {"name": "python3", "display_name": "Python 3"}})
        nbformat.write(nb, out / f"{name}.ipynb")
        print("wrote", out / f"{name}.ipynb")


if __name__ == "__main__":
    main()
