"""Runs -> one rerun recording (.rrd file or a live viewer) with a blueprint.

Several Runs (a raw log, its replay, a comparison) go into the same recording, each under its
own entity prefix ``/<source>``; all share two timelines: ``t`` (time since that Run's first
sample, so Runs from different clocks line up) and ``log_time`` (the source clock ``t_ns``).

Entity layout per source (only what the Run has is logged):

- ``/<source>/legs/<leg>/<group>``: one series per joint of the leg, for the groups q, dq,
  tau_cmd, tau_meas, a_act, a_rina, res (y) and yhat (ŷ)
- ``/<source>/base_velocity/<vx|vy|wz>/<cmd|est|gt>``: expected (b_ex) vs actual base twist, base frame
- ``/<source>/contacts/<leg>`` (contact flags) and ``/<source>/foot_force/<leg>`` (normal forces)
- ``/<source>/world``: the robot in 3D (``links/<body>``), ``feet``, ``forces``, ``base_path``
- ``/<source>/info`` (Markdown: declared payload, stages, sources) and ``/<source>/events`` (text log)
- ``/diagnosis``: the diagnose command's results.json, when given

Bulk data is sent column-wise (``send_columns``), one call per entity, never one log per sample.
"""

from __future__ import annotations

import re
import sys
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import numpy.typing as npt

from rina_logs._optional import requires_extra
from rina_logs.errors import ConfigError, ModelError, OutputExists
from rina_logs.export.rerun_scene import (
    EPOCH_2000_NS,
    TIMELINE,
    base_pose,
    diagnosis_markdown,
    log_events,
    log_robot,
    run_summary,
    time_columns,
)
from rina_logs.export.robot_geometry import base_body, quat_apply
from rina_logs.files import atomic_write
from rina_logs.robots.model import RobotModel, load_robot
from rina_logs.run import LEGS, Run

with requires_extra("view"):
    import rerun as rr
    import rerun.blueprint as rrb

FloatArray = npt.NDArray[np.float64]

APPLICATION_ID = "rina-logs"
JOINT_GROUPS: tuple[str, ...] = ("q", "dq", "tau_cmd", "tau_meas", "a_act", "a_rina", "res", "yhat")
JOINT_VIEWS: tuple[tuple[str, tuple[str, ...]], ...] = (
    ("joint position q [rad]", ("q",)),
    ("joint velocity q̇ [rad/s]", ("dq",)),
    ("torque: a_ex (tau_cmd), measured, a_act, a_rina [N·m]", ("tau_cmd", "tau_meas", "a_act", "a_rina")),
    ("residual y = a_act − a_ex and compensation ŷ [N·m]", ("res", "yhat")),
)
VELOCITY_AXES: tuple[str, ...] = ("vx", "vy", "wz")
LEGEND_MAX_LINES = 6
# the 3D camera starts behind and to the left of the robot, looking at its base, and follows the base
EYE_OFFSET_M = (-0.75, -1.05, 0.6)
_UNSAFE = re.compile(r"[^A-Za-z0-9_-]+")
RESERVED_NAMES = frozenset({"diagnosis"})


@dataclass
class SourceLayout:
    """What was logged for one source: its name and the entity paths that hold data."""

    name: str
    entities: set[str] = field(default_factory=set)
    legs: list[str] = field(default_factory=list)
    series: dict[str, int] = field(default_factory=dict)  # entity -> number of lines it draws
    eye: rrb.EyeControls3D | None = None  # the 3D view's starting camera, when the robot is drawn


def source_names(runs: Sequence[Run], names: Sequence[str] | None = None) -> list[str]:
    """Return one entity-path-safe, unique name per Run: ``names`` if given, else the file stems."""
    if names is not None:
        if len(names) != len(runs):
            raise ConfigError(f"got {len(names)} name(s) for {len(runs)} Run(s): one name per Run", parameter="names")
        cleaned = [_UNSAFE.sub("_", n).strip("_") for n in names]
        for raw, clean in zip(names, cleaned, strict=True):
            if not clean or clean in RESERVED_NAMES:
                raise ConfigError(f"source name {raw!r} is empty or reserved ({sorted(RESERVED_NAMES)})")
        dupes = sorted({n for n in cleaned if cleaned.count(n) > 1})
        if dupes:
            raise ConfigError(f"source names must be unique; repeated: {dupes}")
        return cleaned
    out: list[str] = []
    for i, run in enumerate(runs):
        base = _UNSAFE.sub("_", run.path.stem).strip("_") if run.path is not None else ""
        base = base or f"run{i}"
        if base in RESERVED_NAMES:
            base += "_run"
        name, k = base, 2
        while name in out:
            name, k = f"{base}_{k}", k + 1
        out.append(name)
    return out


def _leg_of(joint: str) -> str:
    head = joint.split("_", 1)[0]
    return head if head in LEGS else "other"


def _column(run: Run, name: str) -> FloatArray | None:
    return run.table[name].to_numpy(dtype=np.float64) if name in run.table.columns else None


def _send_series(
    rec: rr.RecordingStream, entity: str, times: list[rr.TimeColumn], series: list[tuple[str, FloatArray]]
) -> int:
    """Send (name, values) series as one multi-line scalar entity; return the number of lines sent."""
    if not series:
        return 0
    values = np.column_stack([v for _, v in series])
    n, k = values.shape
    rec.log(entity, rr.SeriesLines(names=[name for name, _ in series]), static=True)
    cols = rr.Scalars.columns(scalars=values.reshape(-1))
    rec.send_columns(entity, indexes=times, columns=cols.partition([k] * n) if k > 1 else cols)
    return int(k)


def _body_velocity(run: Run, linvel: str, quat_order: Sequence[str]) -> FloatArray | None:
    """Return the world-frame velocity group ``linvel`` rotated into the base frame, (N, 3)."""
    if not run.has(linvel):
        return None
    v_world = run.array(linvel)
    quat_src = next((p for p in quat_order if run.has(p)), None)
    if quat_src is None:
        return v_world  # no orientation at all: the base is taken as level and heading along x
    quat = run.array(quat_src)
    quat = quat / np.maximum(np.linalg.norm(quat, axis=1, keepdims=True), 1e-12)
    conj = quat * np.array([1.0, -1.0, -1.0, -1.0])
    return quat_apply(conj, v_world)


def base_velocity_series(run: Run) -> dict[str, list[tuple[str, FloatArray]]]:
    """Return, per axis (vx, vy, wz), the expected (cmd) and actual (est, gt) base-frame series."""
    out: dict[str, list[tuple[str, FloatArray]]] = {axis: [] for axis in VELOCITY_AXES}
    for axis in VELOCITY_AXES:
        cmd = _column(run, f"cmd_{axis}")
        if cmd is not None:
            out[axis].append(("cmd", cmd))
    for label, linvel, angvel, quats in (
        ("est", "est_linvel", "est_angvel", ("est_quat", "gt_quat", "imu_quat")),
        ("gt", "gt_linvel", "gt_angvel", ("gt_quat", "est_quat", "imu_quat")),
    ):
        v_body = _body_velocity(run, linvel, quats)
        if v_body is not None:
            out["vx"].append((label, v_body[:, 0]))
            out["vy"].append((label, v_body[:, 1]))
        wz = _column(run, f"{angvel}_z")
        if wz is not None:
            out["wz"].append((label, wz))
    return out


def _log_joint_series(rec: rr.RecordingStream, layout: SourceLayout, run: Run, times: list[rr.TimeColumn],
                      tag: str) -> None:  # fmt: skip
    legs: dict[str, list[str]] = {}
    for joint in run.joints:
        legs.setdefault(_leg_of(joint), []).append(joint)
    layout.legs = list(legs)
    for leg, joints in legs.items():
        for grp in JOINT_GROUPS:
            entity = f"/{layout.name}/legs/{leg}/{grp}"
            series = [(f"{tag}{grp} {j}", v) for j in joints if (v := _column(run, f"{grp}_{j}")) is not None]
            if count := _send_series(rec, entity, times, series):
                layout.entities.add(entity)
                layout.series[entity] = count


def _log_base_and_contacts(rec: rr.RecordingStream, layout: SourceLayout, run: Run, times: list[rr.TimeColumn],
                           tag: str) -> None:  # fmt: skip
    for axis, series in base_velocity_series(run).items():
        for label, values in series:
            entity = f"/{layout.name}/base_velocity/{axis}/{label}"
            if count := _send_series(rec, entity, times, [(f"{tag}{label} {axis}", values)]):
                layout.entities.add(entity)
                layout.series[entity] = count
    for leg in LEGS:
        flag_cols = (("contact", f"contact_{leg}"), ("gt", f"gt_contact_{leg}"))
        force_cols = (("foot_force", f"foot_force_{leg}"), ("gt_force", f"gt_force_{leg}"), ("fhat_z", f"fhat_{leg}_z"))
        for kind, cols in (("contacts", flag_cols), ("foot_force", force_cols)):
            entity = f"/{layout.name}/{kind}/{leg}"
            series = [(f"{tag}{lbl} {leg}", v) for lbl, col in cols if (v := _column(run, col)) is not None]
            if count := _send_series(rec, entity, times, series):
                layout.entities.add(entity)
                layout.series[entity] = count


def _eye(root: str, run: Run, robot: RobotModel, logged: list[str]) -> rrb.EyeControls3D:
    """Return a camera that frames the robot at its first pose and tracks its base link."""
    pos, _, _ = base_pose(run)
    start = pos[0] if len(pos) else np.zeros(3)
    body = base_body(robot)
    base = f"{root}/links/{body}" if body else None
    return rrb.EyeControls3D(
        kind=rrb.Eye3DKind.Orbital,
        position=start + np.asarray(EYE_OFFSET_M),
        look_target=start,
        eye_up=(0.0, 0.0, 1.0),
        tracking_entity=base if base in logged else None,
    )


def _log_source(
    rec: rr.RecordingStream, name: str, run: Run, robot: RobotModel | None, *, epoch: bool, prefix_names: bool
) -> SourceLayout:
    """Log one Run under ``/<name>``; return what was logged."""
    layout = SourceLayout(name=name)
    times = time_columns(run.t_ns, int(run.t_ns[0]), epoch)
    tag = f"{name} " if prefix_names else ""
    _log_joint_series(rec, layout, run, times, tag)
    _log_base_and_contacts(rec, layout, run, times, tag)
    pose_note: str | None = None
    if robot is not None:
        try:
            same_joints = list(robot.joint_names) == run.joints
            model = robot if same_joints else load_robot(robot.path, joint_names=tuple(run.joints))
            logged, pose_note = log_robot(rec, f"/{name}/world", run, model, times)
            layout.entities.update([*logged, f"/{name}/world"])
            layout.eye = _eye(f"/{name}/world", run, model, logged)
        except ModelError as err:  # the timelines are still worth having without the 3D view
            pose_note = f"not drawn: {err}"
    summary = run_summary(name, run, pose_note)
    rec.log(f"/{name}/info", rr.TextDocument(summary, media_type=rr.MediaType.MARKDOWN), static=True)
    log_events(rec, f"/{name}/events", run, epoch)
    layout.entities.update({f"/{name}/info", f"/{name}/events"})
    return layout


def _series_view(name: str, paths: list[str], series: dict[str, int]) -> rrb.TimeSeriesView | None:
    """Return a time-series view of the logged ``paths``; its legend only when it stays small."""
    present = [p for p in paths if p in series]
    if not present:
        return None
    # a legend of more than a few lines covers half the plot (four Runs overlaid make 12-32 lines);
    # then the lines are named on hover and in the selection panel instead
    lines = sum(series[p] for p in present)
    legend = rrb.PlotLegend(corner=rrb.Corner2D.RightTop, visible=lines <= LEGEND_MAX_LINES)
    return rrb.TimeSeriesView(name=name, origin="/", contents=present, plot_legend=legend)


def view_blueprint(layouts: list[SourceLayout], *, diagnosis: bool) -> rrb.Blueprint:
    """Return the blueprint: an overview tab (3D, base velocity, contacts, notes) and one tab per leg."""
    logged = set().union(*(lay.entities for lay in layouts))
    series = {path: count for lay in layouts for path, count in lay.series.items()}
    names = [lay.name for lay in layouts]
    scenes = [rrb.Spatial3DView(name=f"{lay.name}: robot", origin=f"/{lay.name}/world", line_grid=True,
                                eye_controls=lay.eye)
              for lay in layouts if f"/{lay.name}/world" in logged]  # fmt: skip
    velocity = [_series_view(f"{axis}: expected (cmd) vs actual, base frame", [
        f"/{n}/base_velocity/{axis}/{lbl}" for n in names for lbl in ("cmd", "est", "gt")], series)
        for axis in VELOCITY_AXES]  # fmt: skip
    contact = [
        _series_view("contacts", [f"/{n}/contacts/{leg}" for n in names for leg in LEGS], series),
        _series_view("foot forces [N]", [f"/{n}/foot_force/{leg}" for n in names for leg in LEGS], series),
    ]
    docs: list[rrb.View] = [rrb.TextDocumentView(name=f"{n}: run", origin=f"/{n}/info") for n in names]
    if diagnosis:
        docs.insert(0, rrb.TextDocumentView(name="diagnosis", origin="/diagnosis"))
    notes = rrb.Vertical(rrb.Tabs(*docs), rrb.TextLogView(name="events", origin="/", contents=[
        f"/{n}/events" for n in names]))  # fmt: skip
    columns: list[rrb.Container | rrb.View] = []
    if scenes:
        columns.append(rrb.Vertical(*scenes))
    for group in ([v for v in velocity if v is not None], [v for v in contact if v is not None]):
        if group:
            columns.append(rrb.Vertical(*group))
    columns.append(notes)
    tabs: list[rrb.Container] = [rrb.Horizontal(*columns, name="overview")]
    legs = [leg for leg in (*LEGS, "other") if any(leg in lay.legs for lay in layouts)]
    for leg in legs:
        views = [_series_view(title, [f"/{n}/legs/{leg}/{g}" for n in names for g in groups], series)
                 for title, groups in JOINT_VIEWS]  # fmt: skip
        present = [v for v in views if v is not None]
        if present:
            tabs.append(rrb.Grid(*present, grid_columns=2, name=f"{leg} leg"))
    # open on the shared `t` timeline so Runs from different clocks play side by side
    return rrb.Blueprint(rrb.Tabs(*tabs), rrb.TimePanel(timeline=TIMELINE, state="expanded"), collapse_panels=False)


def log_runs(
    rec: rr.RecordingStream,
    runs: Sequence[Run],
    *,
    names: Sequence[str] | None = None,
    diagnosis: Path | None = None,
    robot: RobotModel | None = None,
) -> rrb.Blueprint:
    """Log every Run into ``rec`` (one entity prefix per source) and return the matching blueprint."""
    if not runs:
        raise ConfigError("no Runs to view")
    labels = source_names(runs, names)
    doc = diagnosis_markdown(diagnosis) if diagnosis is not None else None  # read first: fail before logging
    epoch = all(int(run.t_ns[0]) >= EPOCH_2000_NS for run in runs)
    rec.send_recording_name(" + ".join(labels))
    if epoch:
        rec.send_recording_start_time_nanos(min(int(run.t_ns[0]) for run in runs))
    layouts = [_log_source(rec, n, run, robot, epoch=epoch, prefix_names=len(runs) > 1)
               for n, run in zip(labels, runs, strict=True)]  # fmt: skip
    if doc is not None:
        rec.log("/diagnosis", rr.TextDocument(doc, media_type=rr.MediaType.MARKDOWN), static=True)
    return view_blueprint(layouts, diagnosis=doc is not None)


def export_rrd(
    runs: list[Run],
    path: Path,
    *,
    diagnosis: Path | None = None,
    names: list[str] | None = None,
    robot: RobotModel | None = None,
    overwrite: bool = False,
) -> Path:
    """Write the Runs as one .rrd recording with its blueprint, atomically; return the path written.

    ``robot`` defaults to the bundled Go1 model. An existing file is replaced only with ``overwrite``;
    an input Run is never overwritten.
    """
    target = Path(path)
    if target.suffix != ".rrd":
        raise ConfigError(f"the recording file name must end in .rrd, got {target.name!r}", path=target)
    model = robot if robot is not None else load_robot()

    def write(tmp: Path) -> None:
        rec = rr.RecordingStream(APPLICATION_ID)
        try:
            rec.save(tmp)
            rec.send_blueprint(log_runs(rec, runs, names=names, diagnosis=diagnosis, robot=model))
            rec.flush()
        finally:
            rec.disconnect()

    inputs = [r.path for r in runs if r.path is not None]
    try:
        return atomic_write(target, write, inputs=inputs, overwrite=overwrite)
    except OutputExists as err:
        if not err.replaceable:  # the target is one of the input Runs
            msg = "refusing to overwrite an input Run with the recording"
            raise OutputExists(msg, path=target, replaceable=False) from err
        raise


def spawn_view(
    runs: list[Run],
    *,
    diagnosis: Path | None = None,
    names: list[str] | None = None,
    robot: RobotModel | None = None,
) -> None:
    """Start (or connect to) a local rerun viewer and stream the Runs into it.

    The viewer is the ``rerun`` executable beside this Python (rerun-sdk installs it there), else
    the first one on PATH.
    """
    model = robot if robot is not None else load_robot()
    rec = rr.RecordingStream(APPLICATION_ID)
    beside = Path(sys.executable).with_name("rerun")
    try:
        rr.spawn(recording=rec, executable_path=str(beside) if beside.is_file() else None)
        blueprint = log_runs(rec, runs, names=names, diagnosis=diagnosis, robot=model)
        rec.send_blueprint(blueprint)
        rec.flush()
    except (RuntimeError, OSError) as err:
        first_line = (str(err).strip().splitlines() or [type(err).__name__])[0]
        message = f"could not stream to a rerun viewer ({first_line}): write a .rrd file instead"
        raise ConfigError(message, parameter="save") from err
    finally:
        rec.disconnect()
