"""Closed-loop check of the nominal controller Φ in a minimal MuJoCo loop: speed per part and tracking table.

    .venv/bin/python benchmarks/controller_speed.py                # timing JSON (10 s operator-style mix)
    .venv/bin/python benchmarks/controller_speed.py --table        # 60 s tracking table, every payload x profile
    .venv/bin/python benchmarks/controller_speed.py --whole-command --duration 60   # `rina-logs twin run`, one core

--preset picks the controller configuration (twin preset: go1, the default, or legacy). --whole-command times the
whole command (interpreter start-up, imports, plant build, the 60 s closed loop with the preset's plant, joint
drive and estimate, writing the MCAP log) for each preset in --presets, pinned to one core, and reports simulated
seconds per CPU second of the child (robust to other load) and per wall second, with the ratio to the first preset
measured in the same process. Goal: >= 3x real time for go1.

The loop is deliberately self-contained (the twin harness lives in replay/twin/sim.py): it loads the bundled
go1.xml into MuJoCo, welds payload boxes to the trunk in a copy of the XML, starts from keyframe "stand",
runs the controller at 500 Hz with two 1 kHz mj_steps per control step, and feeds it the true state.

Tracking metric (the paper compares b_ex with the actual base velocity), over samples with t >= t_settle + 1 s:
    lin_rmse = sqrt(mean_t[(vx_cmd - vx)² + (vy_cmd - vy)²])   (actual vx, vy: base velocity in the base frame)
    ang_rmse = sqrt(mean_t[(wz_cmd - wz)²])                     (actual wz: base yaw rate, base frame)
where the command is the ramped b_ex handed to the controller. A fall is base height < 0.15 m or
|roll| or |pitch| > 0.8 rad.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import re
import time
from collections.abc import Callable
from dataclasses import dataclass

os.environ.setdefault("RERUN_ANALYTICS", "0")
for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):  # one core, as the goal says
    os.environ.setdefault(_var, "1")

import mujoco  # noqa: E402
import numpy as np  # noqa: E402

from rina_logs.replay.twin import controller as ctl  # noqa: E402
from rina_logs.robots.model import default_model_path  # noqa: E402
from rina_logs.spatial import quat_to_rpy  # noqa: E402

CONTROL_DT = 0.002
SETTLE = 0.5
MOUNT_KG = 1.50
LB = 0.45359237

PAYLOADS: dict[str, tuple[float, float, float]] = {  # label -> (extra kg, x, y) on top of the mount
    "mount only": (0.0, 0.0, 0.0),
    "10 lb centred": (10 * LB, 0.0, 0.0),
    "7.5 lb F": (7.5 * LB, 0.0762, 0.0),
    "7.5 lb L": (7.5 * LB, 0.0, 0.0381),
    "7.5 lb FL": (7.5 * LB, 0.0889, 0.0254),
}


def _box(name: str, mass: float, x: float, y: float, z: float) -> str:
    sx, sy, sz = 0.08, 0.05, 0.02
    ixx, iyy, izz = (mass / 3 * (sy**2 + sz**2), mass / 3 * (sx**2 + sz**2), mass / 3 * (sx**2 + sy**2))
    return (
        f'<body name="{name}" pos="{x} {y} {z}"><inertial pos="0 0 0" mass="{mass}" '
        f'diaginertia="{ixx} {iyy} {izz}"/><geom type="box" size="{sx} {sy} {sz}" contype="0" '
        f'conaffinity="0" rgba="0.8 0.5 0.2 1"/></body>'
    )


def plant_xml(extra_kg: float = 0.0, x: float = 0.0, y: float = 0.0) -> str:
    """Return go1.xml with the 1.50 kg mount and an optional payload box welded on top of the trunk."""
    xml = default_model_path().read_text()
    bodies = _box("mount", MOUNT_KG, 0.0, 0.0, 0.067)
    if extra_kg > 0:
        bodies += _box("payload", extra_kg, x, y, 0.107)
    out, n = re.subn(r'(<site name="imu"[^>]*/>)', lambda m: m.group(1) + bodies, xml, count=1)
    assert n == 1, "go1.xml has no imu site to anchor the payload"
    return out


def ramp(t: float, t0: float, t1: float, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Return the linear blend from a (at t0) to b (at t1)."""
    s = min(max((t - t0) / (t1 - t0), 0.0), 1.0)
    return a + (b - a) * s


PROFILES = ("forward 0.5", "lateral 0.3", "yaw 0.6", "mixed")
MIXED = [
    (0.5, 0, 0),
    (0.5, 0, 0.4),
    (0, 0, 0),
    (-0.3, 0, 0),
    (0, 0.3, 0),
    (0, -0.3, 0),
    (0, 0, 0.6),
    (0.3, 0, -0.5),
    (0, 0, -0.6),
    (0.4, 0.15, 0),
    (0, 0, 0),
]


def command(profile: str, t: float) -> np.ndarray:
    """Return b_ex (6,) of ``profile`` at time t: zero while settling, then ramped (0.5 s) to the targets."""
    zero = np.zeros(6)
    if t < SETTLE:
        return zero
    if profile == "mixed":  # operator-style: a new command every 4 s, each reached by a 0.5 s ramp
        k = int((t - SETTLE) // 4.0)
        prev = np.array(MIXED[(k - 1) % len(MIXED)]) if k > 0 else np.zeros(3)
        cur = np.array(MIXED[k % len(MIXED)])
        t_k = SETTLE + 4.0 * k
        v = ramp(t, t_k, t_k + 0.5, prev, cur)
    else:
        target = {"forward 0.5": (0.5, 0, 0), "lateral 0.3": (0, 0.3, 0), "yaw 0.6": (0, 0, 0.6)}[profile]
        v = ramp(t, SETTLE, SETTLE + 0.5, np.zeros(3), np.array(target, dtype=float))
    out = zero.copy()
    out[0], out[1], out[5] = v
    return out


@dataclass
class LoopResult:
    """Outcome of one closed-loop run."""

    fell: bool
    t_end: float
    lin_rmse: float
    ang_rmse: float
    step_s: np.ndarray  # controller seconds per step
    sim_s: float


def observe(d: mujoco.MjData, t: float) -> ctl.ControllerObs:
    """Return the true state of the MuJoCo plant as the controller sees it."""
    return ctl.ControllerObs(
        t=t,
        base_pos=d.qpos[0:3].copy(),
        base_quat_wxyz=d.qpos[3:7].copy(),
        base_linvel_world=d.qvel[0:3].copy(),
        base_angvel_body=d.qvel[3:6].copy(),
        q=d.qpos[7:19].copy(),
        dq=d.qvel[6:18].copy(),
    )


def run_loop(
    profile: str,
    duration: float,
    payload: str = "mount only",
    controller: ctl.WBICController | None = None,
    clock: Callable[[], float] = time.perf_counter,
) -> LoopResult:
    """Return fall flag, tracking RMSEs and timings (by ``clock``) of ``duration`` s of ``profile``."""
    m = mujoco.MjModel.from_xml_string(plant_xml(*PAYLOADS[payload]))
    d = mujoco.MjData(m)
    mujoco.mj_resetDataKeyframe(m, d, m.key("stand").id)
    mujoco.mj_forward(m, d)
    c = ctl.WBICController() if controller is None else controller
    c.clock = clock
    n_sub = round(CONTROL_DT / m.opt.timestep)
    n = round(duration / CONTROL_DT)
    err_lin, err_ang, step_s = [], [], np.zeros(n)
    sim_s = 0.0
    fell, t = False, 0.0
    for k in range(n):
        t = k * CONTROL_DT
        b_ex = command(profile, t)
        obs = observe(d, t)
        t_a = clock()
        out = c.step(obs, b_ex)
        t_b = clock()
        d.ctrl[:] = out.tau
        mujoco.mj_step(m, d, n_sub)
        sim_s += clock() - t_b
        step_s[k] = t_b - t_a
        roll, pitch, _ = quat_to_rpy(d.qpos[3:7])
        if d.qpos[2] < 0.15 or abs(roll) > 0.8 or abs(pitch) > 0.8:
            fell = True
            break
        if t >= SETTLE + 1.0:
            rot = ctl.rotation_from_quat_wxyz(d.qpos[3:7])
            v_b = rot.T @ d.qvel[0:3]
            err_lin.append((b_ex[0] - v_b[0]) ** 2 + (b_ex[1] - v_b[1]) ** 2)
            err_ang.append((b_ex[5] - d.qvel[5]) ** 2)
    lin = math.sqrt(float(np.mean(err_lin))) if err_lin else math.nan
    ang = math.sqrt(float(np.mean(err_ang))) if err_ang else math.nan
    return LoopResult(fell, t, lin, ang, step_s[: k + 1], sim_s)


def whole_command(presets: list[str], duration: float) -> dict[str, object]:
    """Return wall and CPU time of ``rina-logs twin run`` (mount, indoor, ``duration`` s) per preset, one core."""
    import resource
    import subprocess
    import sys
    import tempfile

    def pin() -> None:  # one core, as the goal says
        if hasattr(os, "sched_setaffinity"):
            os.sched_setaffinity(0, {sorted(os.sched_getaffinity(0))[0]})

    out: dict[str, object] = {
        "duration_s": duration,
        "command": "rina-logs twin run --scenario mount --twin P "
        f"--duration {duration:g} --no-progress --out FILE.mcap",
        "presets": {},
    }
    rows: dict[str, dict[str, float]] = {}
    with tempfile.TemporaryDirectory(prefix="rina-speed-") as tmp:
        for preset in presets:
            before = resource.getrusage(resource.RUSAGE_CHILDREN)
            start = time.perf_counter()
            subprocess.run(
                [
                    sys.executable,
                    "-m",
                    "rina_logs",
                    "twin",
                    "run",
                    "--scenario",
                    "mount",
                    "--twin",
                    preset,
                    "--duration",
                    f"{duration:g}",
                    "--no-progress",
                    "--force",
                    "--out",
                    f"{tmp}/{preset}.mcap",
                ],
                check=True,
                preexec_fn=pin,
                capture_output=True,
            )
            wall = time.perf_counter() - start
            after = resource.getrusage(resource.RUSAGE_CHILDREN)
            cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
            rows[preset] = {
                "wall_s": round(wall, 2),
                "cpu_s": round(cpu, 2),
                "real_time_factor_cpu": round(duration / cpu, 2),
                "real_time_factor_wall": round(duration / wall, 2),
            }
    base = rows[presets[0]]["cpu_s"]
    for row in rows.values():
        row[f"cpu_ratio_to_{presets[0]}"] = round(row["cpu_s"] / base, 2)
    out["presets"] = rows
    return out


def main() -> None:
    """Print timing JSON (per-step means by part, RTF on one core), or the tracking table with --table."""
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--table", action="store_true", help="run the 60 s tracking table")
    ap.add_argument("--duration", type=float, default=None, help="seconds per run (10 timing, 60 table)")
    ap.add_argument(
        "--clock",
        choices=("cpu", "wall"),
        default="cpu",
        help="cpu: this thread's CPU time (robust to other load on the machine); wall: perf_counter",
    )
    ap.add_argument("--payloads", default=",".join(PAYLOADS), help="comma-separated payload labels for --table")
    ap.add_argument("--profiles", default=",".join(PROFILES), help="comma-separated command profiles for --table")
    ap.add_argument("--preset", default="go1", help="twin preset whose controller configuration is timed")
    ap.add_argument("--whole-command", action="store_true", help="time `rina-logs twin run` per preset")
    ap.add_argument("--presets", default="legacy,go1", help="comma-separated presets for --whole-command")
    args = ap.parse_args()
    if args.whole_command:
        print(json.dumps(whole_command(args.presets.split(","), args.duration or 60.0), indent=1))
        return
    if not args.table:
        dur = args.duration or 10.0
        from rina_logs.replay.twin.presets import controller_config

        c = ctl.WBICController(config=controller_config(args.preset))
        r = run_loop("mixed", dur, controller=c, clock=time.thread_time if args.clock == "cpu" else time.perf_counter)
        n = len(r.step_s)
        print(
            json.dumps(
                {
                    "profile": "mixed",
                    "preset": args.preset,
                    "clock": args.clock,
                    "duration_s": dur,
                    "fell": r.fell,
                    "controller_us_per_step": {
                        **{k: round(1e6 * v / c.steps, 1) for k, v in c.timing.items()},
                        "total_mean": round(1e6 * float(r.step_s.mean()), 1),
                        "total_median": round(1e6 * float(np.median(r.step_s)), 1),
                        "total_p95": round(1e6 * float(np.percentile(r.step_s, 95)), 1),
                    },
                    "sim_us_per_control_step": round(1e6 * r.sim_s / n, 1),
                    "real_time_factor": round(dur / (float(r.step_s.sum()) + r.sim_s), 2),
                    "lin_rmse": round(r.lin_rmse, 4),
                    "ang_rmse": round(r.ang_rmse, 4),
                },
                indent=1,
            )
        )
        return
    dur = args.duration or 60.0
    rows = []
    payloads, profiles = args.payloads.split(","), args.profiles.split(",")
    for name in payloads + profiles:
        if name not in PAYLOADS and name not in PROFILES:
            ap.error(f"unknown payload or profile {name!r}; known: {[*PAYLOADS, *PROFILES]}")
    for payload in payloads:
        for profile in profiles:
            r = run_loop(profile, dur, payload)
            rows.append(
                {
                    "payload": payload,
                    "profile": profile,
                    "fell": r.fell,
                    "t_end": round(r.t_end, 3),
                    "lin_rmse": round(r.lin_rmse, 4),
                    "ang_rmse": round(r.ang_rmse, 4),
                }
            )
            print(json.dumps(rows[-1]), flush=True)


if __name__ == "__main__":
    main()
