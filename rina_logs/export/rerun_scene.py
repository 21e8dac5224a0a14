"""The 3D scene and the text annotations of a rerun recording (used by ``rerun_view``).

The robot is drawn from its model's primitive geoms, logged once as static data under each link,
and animated by one column of world-from-link transforms per link. Feet are points coloured by
contact state; contact forces are arrows at the feet, ``FORCE_SCALE_M_PER_N`` metres per newton.
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from rina_logs._optional import requires_extra
from rina_logs.errors import ConfigError, SchemaError
from rina_logs.export.robot_geometry import GeomShape, LinkPoses, link_poses, model_geoms, quat_apply
from rina_logs.robots.model import RobotModel
from rina_logs.run import LEGS, XYZ, Run

with requires_extra("view"):
    import rerun as rr

FloatArray = npt.NDArray[np.float64]

TIMELINE = "t"  # duration since each Run's first sample: Runs from different clocks line up
LOG_TIMELINE = "log_time"  # the source clock (t_ns), for matching against the original log
EPOCH_2000_NS = 946_684_800 * 10**9  # t_ns after 2000-01-01 is taken as Unix time
FORCE_SCALE_M_PER_N = 0.002  # a 100 N stance force draws as a 0.2 m arrow
BASE_PATH_POINTS = 2000  # the static base trajectory is decimated to at most this many points
STANCE_RGBA = (40, 200, 90, 255)
SWING_RGBA = (150, 150, 150, 255)
FORCE_RGBA = (230, 120, 30, 255)


def base_pose(run: Run) -> tuple[FloatArray, FloatArray, str]:
    """Return base position (N, 3), orientation (N, 4, w x y z) and a note saying which columns gave them."""
    n = len(run)
    pos_src = next((p for p in ("est_pos", "gt_pos") if run.has(p)), None)
    quat_src = next((p for p in ("est_quat", "gt_quat", "imu_quat") if run.has(p)), None)
    pos = run.array(pos_src) if pos_src else np.zeros((n, 3))
    quat = run.array(quat_src) if quat_src else np.tile([1.0, 0.0, 0.0, 0.0], (n, 1))
    note = (
        f"position from {pos_src or 'nothing (drawn at the origin)'}, orientation from {quat_src or 'nothing (level)'}"
    )
    # flagged non-finite samples are allowed in a Run; draw those rows level / at the origin, and say so
    bad_quat = ~np.isfinite(quat).all(axis=1) | (np.linalg.norm(np.nan_to_num(quat), axis=1) < 1e-9)
    bad_pos = ~np.isfinite(pos).all(axis=1)
    if bad_quat.any() or bad_pos.any():
        quat, pos = quat.copy(), pos.copy()
        quat[bad_quat] = (1.0, 0.0, 0.0, 0.0)
        pos[bad_pos] = 0.0
        note += f"; {int(np.count_nonzero(bad_quat | bad_pos))} row(s) without a finite pose drawn level at the origin"
    return pos, quat, note


def _rgba8(rgba: Sequence[float]) -> list[int]:
    return [round(255 * min(max(c, 0.0), 1.0)) for c in rgba]


def _log_shapes(rec: rr.RecordingStream, path: str, shapes: list[GeomShape]) -> None:
    """Log a body's shapes once, static, in the body frame (one entity per shape kind)."""
    by_kind: dict[str, list[GeomShape]] = {}
    for s in shapes:
        by_kind.setdefault(s.kind, []).append(s)
    for kind, group in by_kind.items():
        centers = np.array([s.pos for s in group])
        quats_wxyz = np.array([s.quat_wxyz for s in group])
        quats = [rr.Quaternion(xyzw=q[[1, 2, 3, 0]]) for q in quats_wxyz]
        colors = [_rgba8(s.rgba) for s in group]
        size = np.array([s.size for s in group])
        labels = [s.name for s in group]
        entity = f"{path}/{kind}"
        # every kind gets the same colours, hover labels and orientation; only its size fields differ
        common: dict[str, Any] = {"quaternions": quats, "colors": colors, "labels": labels, "show_labels": False}
        archetype: Any
        if kind == "box":
            archetype = rr.Boxes3D(half_sizes=size, centers=centers, fill_mode="solid", **common)
        elif kind in ("sphere", "ellipsoid"):
            half = np.repeat(size[:, :1], 3, axis=1) if kind == "sphere" else size
            archetype = rr.Ellipsoids3D(half_sizes=half, centers=centers, fill_mode="solid", **common)
        elif kind == "cylinder":
            archetype = rr.Cylinders3D(
                lengths=2 * size[:, 1], radii=size[:, 0], centers=centers, fill_mode="solid", **common
            )
        else:  # capsule: MuJoCo centres it on pos along its z; rerun starts it at the translation
            start = centers + quat_apply(quats_wxyz, np.column_stack((np.zeros((len(group), 2)), -size[:, 1])))
            archetype = rr.Capsules3D(lengths=2 * size[:, 1], radii=size[:, 0], translations=start, **common)
        rec.log(entity, archetype, static=True)


def _contact_flags(run: Run, leg: str) -> npt.NDArray[np.bool_] | None:
    for col in (f"contact_{leg}", f"gt_contact_{leg}"):
        if col in run.table.columns:
            return np.asarray(run.table[col].to_numpy(dtype=np.float64) > 0.5)
    return None


def _force_vectors(run: Run, leg: str) -> FloatArray | None:
    """Return the leg's contact force in the world frame (N, 3): fhat, else a normal force along z."""
    cols = [f"fhat_{leg}_{a}" for a in XYZ]
    if all(c in run.table.columns for c in cols):
        return np.asarray(run.table[cols].to_numpy(dtype=np.float64))
    for col in (f"foot_force_{leg}", f"gt_force_{leg}"):
        if col in run.table.columns:
            f = run.table[col].to_numpy(dtype=np.float64)
            return np.column_stack((np.zeros((len(f), 2)), f))
    return None


def _log_payload(rec: rr.RecordingStream, root: str, run: Run, robot: RobotModel, links: list[str]) -> None:
    """Draw the declared payload as a labelled sphere at its offset on the base link (it moves with the base)."""
    p = run.meta.payload
    model = robot.model
    base = next((link for link in links if model.frames[model.getFrameId(link)].parentJoint == 1), None)
    if not p.declared or p.offset_m is None or len(p.offset_m) != 3 or base is None:
        return
    mass = f", {p.mass_kg} kg" if p.mass_kg is not None else ""
    radius = 0.03 if p.mass_kg is None else 0.02 + 0.01 * min(p.mass_kg, 5.0)
    rec.log(
        f"{root}/links/{base}/payload",
        rr.Points3D(
            [p.offset_m],
            radii=radius,
            colors=[(220, 60, 60, 255)],
            labels=[f"payload {p.label}{mass}"],
            show_labels=False,
        ),  # a label this size hides the robot in a small view; hover names it
        static=True,
    )


def _log_feet_and_forces(
    rec: rr.RecordingStream, root: str, run: Run, poses: LinkPoses, times: list[rr.TimeColumn]
) -> list[str]:
    """Log the feet (coloured by contact) and the contact-force arrows at them; return the entity paths."""
    legs = [leg for leg in LEGS if leg in poses.feet]
    if not legs:
        return []
    n = len(run)
    feet = np.stack([poses.feet[leg] for leg in legs], axis=1).reshape(-1, 3)  # row-major: sample, then leg
    flags = [_contact_flags(run, leg) for leg in legs]
    colors = None
    if all(f is not None for f in flags):
        stance = np.stack([f for f in flags if f is not None], axis=1).reshape(-1)
        colors = np.where(stance[:, None], STANCE_RGBA, SWING_RGBA).astype(np.uint8)
    rec.log(f"{root}/feet", rr.Points3D.from_fields(radii=0.025), static=True)
    rec.send_columns(
        f"{root}/feet",
        indexes=times,
        columns=rr.Points3D.columns(positions=feet, colors=colors).partition([len(legs)] * n),
    )
    logged = [f"{root}/feet"]
    forces = [_force_vectors(run, leg) for leg in legs]
    if all(f is not None for f in forces):
        vec = np.stack([f for f in forces if f is not None], axis=1).reshape(-1, 3) * FORCE_SCALE_M_PER_N
        rec.log(f"{root}/forces", rr.Arrows3D.from_fields(colors=[FORCE_RGBA], radii=0.006), static=True)
        rec.send_columns(
            f"{root}/forces",
            indexes=times,
            columns=rr.Arrows3D.columns(vectors=vec, origins=feet).partition([len(legs)] * n),
        )
        logged.append(f"{root}/forces")
    return logged


def log_robot(
    rec: rr.RecordingStream, root: str, run: Run, robot: RobotModel, times: list[rr.TimeColumn]
) -> tuple[list[str], str]:
    """Log the animated robot, feet and contact forces under ``root``; return the entity paths and a pose note."""
    shapes, skipped = model_geoms(robot.path)
    links = sorted({s.body for s in shapes})
    pos, quat, note = base_pose(run)
    poses: LinkPoses = link_poses(robot, pos, quat, run.array("q"), links)
    if skipped:
        note += f"; {skipped} mesh/plane geom(s) of the model are not drawn"
    rec.log(root, rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
    logged: list[str] = []
    for k, link in enumerate(poses.links):
        entity = f"{root}/links/{link}"
        _log_shapes(rec, entity, [s for s in shapes if s.body == link])
        rec.send_columns(
            entity,
            indexes=times,
            columns=rr.Transform3D.columns(translation=poses.pos[k], quaternion=poses.quat_xyzw[k]),
        )
        logged.append(entity)
    _log_payload(rec, root, run, robot, poses.links)
    logged += _log_feet_and_forces(rec, root, run, poses, times)
    n = len(run)
    step = max(1, n // BASE_PATH_POINTS)
    rec.log(f"{root}/base_path", rr.LineStrips3D([pos[::step]], colors=[(90, 140, 230, 255)], radii=0.004), static=True)
    logged.append(f"{root}/base_path")
    return logged, note


# --- annotations -----------------------------------------------------------------------


def run_summary(name: str, run: Run, pose_note: str | None) -> str:
    """Return a Markdown summary of the Run's metadata: file, robot, declared payload, stages, sources."""
    m = run.meta
    p = m.payload
    if p.declared:
        payload = f"**{p.label}**, mass {p.mass_kg if p.mass_kg is not None else '?'} kg, offset {p.offset_m} m (base)"
    else:
        payload = "undeclared"
    duration = float(run.t[-1]) if len(run) else 0.0
    lines = [
        f"# {name}", "",
        f"- file: `{run.path}`" if run.path else "- file: (in memory)",
        f"- robot: {m.robot.name} (model sha256 {m.robot.model_sha256[:12] or '?'})",
        f"- declared payload: {payload}",
        f"- terrain: {m.terrain or 'not declared'}",
        f"- samples: {len(run)} over {duration:.2f} s, {m.sample_rate_hz:g} Hz",
    ]  # fmt: skip
    if pose_note:
        lines.append(f"- 3D view: {pose_note}")
    if m.sources:
        lines += ["", "## Sources"] + [f"- `{s.path}` ({s.format}): {', '.join(s.topics) or '-'}" for s in m.sources]
    if m.stages:
        lines += ["", "## Stages"] + [f"- {s.name} {json.dumps(s.params, sort_keys=True)}" for s in m.stages]
    if m.effects:
        lines += ["", "## Effects on the plant (twin ground truth)"]
        lines += [f"- {e.name} {json.dumps(e.params, sort_keys=True)}" for e in m.effects]
    if m.notes:
        lines += ["", "## Notes"] + [f"- {note}" for note in m.notes]
    return "\n".join(lines) + "\n"


def time_columns(t_ns: npt.NDArray[np.int64], t0_ns: int, epoch: bool) -> list[rr.TimeColumn]:
    """Return the two index columns: ``t`` (duration since the Run's start) and ``log_time`` (source clock).

    ``log_time`` is a timestamp when the source clock is Unix time (``epoch``), else a duration.
    """
    stamps = np.asarray(t_ns, dtype=np.int64)
    since_start = rr.TimeColumn(TIMELINE, duration=(stamps - t0_ns).astype("timedelta64[ns]"))
    if epoch:
        return [since_start, rr.TimeColumn(LOG_TIMELINE, timestamp=stamps.astype("datetime64[ns]"))]
    return [since_start, rr.TimeColumn(LOG_TIMELINE, duration=stamps.astype("timedelta64[ns]"))]


def log_events(rec: rr.RecordingStream, entity: str, run: Run, epoch: bool) -> int:
    """Log the Run's payload, stages, gaps and flagged columns as a text log on the timelines; return the count."""
    t0 = int(run.t_ns[0])
    events: list[tuple[int, str, str]] = []
    p = run.meta.payload
    events.append((t0, "INFO", f"declared payload: {p.label}" + (f", {p.mass_kg} kg" if p.mass_kg is not None else "")))
    events += [(t0, "DEBUG", f"stage {s.name}: {json.dumps(s.params, sort_keys=True)}") for s in run.meta.stages]
    events += [(t0, "WARN", f"column {c} holds {k} non-finite value(s)") for c, k in run.meta.nonfinite.items()]
    events += [(g.start_t_ns, "WARN", f"gap in {g.topic}: {(g.end_t_ns - g.start_t_ns) * 1e-9:.3f} s, "
                f"{g.missing_samples} sample(s) missing") for g in run.meta.gaps]  # fmt: skip
    events.sort(key=lambda e: e[0])
    stamps = np.array([e[0] for e in events], dtype=np.int64)
    rec.send_columns(
        entity,
        indexes=time_columns(stamps, t0, epoch),
        columns=rr.TextLog.columns(text=[e[2] for e in events], level=[e[1] for e in events]),
    )
    return len(events)


def diagnosis_markdown(path: str | Path) -> str:
    """Return a Markdown rendering of a diagnose ``results.json``: its top-level values, then the whole JSON."""
    p = Path(path)
    if not p.is_file():
        raise ConfigError("diagnosis file not found (pass the results.json that `rina-logs diagnose` wrote)", path=p)
    try:
        data = json.loads(p.read_text(encoding="utf-8"))
    except (json.JSONDecodeError, UnicodeDecodeError) as err:
        raise SchemaError(f"diagnosis file is not JSON: {err}", path=p) from err
    if not isinstance(data, dict):
        raise SchemaError(f"diagnosis file must hold a JSON object, got {type(data).__name__}", path=p)
    lines = ["# Diagnosis", "", f"from `{p}`", ""]
    lines += [f"- **{k}**: {_cell(v)}" for k, v in data.items() if _is_scalar(v)]
    for key, value in data.items():  # lists of records (effects found, RMSE per joint, ...) read best as tables
        if isinstance(value, list) and value and all(isinstance(v, dict) for v in value):
            lines += ["", f"## {key}", "", *_markdown_table(value)]
    lines += ["", "## results.json", "", "```json", json.dumps(data, indent=2, sort_keys=True), "```"]
    return "\n".join(lines) + "\n"


def _is_scalar(value: object) -> bool:
    return value is None or isinstance(value, str | int | float | bool)


def _cell(value: object) -> str:
    if isinstance(value, float):
        return f"{value:.4g}"
    text = value if isinstance(value, str) else json.dumps(value, sort_keys=True)
    return text.replace("|", "\\|").replace("\n", " ")


def _markdown_table(rows: list[dict[str, object]]) -> list[str]:
    """Return Markdown table lines for a list of records (columns: their keys, in first-seen order)."""
    keys: list[str] = []
    for row in rows:
        keys += [k for k in row if k not in keys]
    out = ["| " + " | ".join(keys) + " |", "|" + "---|" * len(keys)]
    out += ["| " + " | ".join(_cell(row.get(k, "")) for k in keys) + " |" for row in rows]
    return out
