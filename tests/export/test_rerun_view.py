"""The .rrd export read back: entities, row counts, values, blueprint, annotations, rerun's own verifier."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from collections import defaultdict
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pytest
import rerun as rr
import rerun.blueprint as rrb
from rerun.chunk import RrdReader

from rina_logs.errors import ConfigError, OutputExists, SchemaError
from rina_logs.export.rerun_view import JOINT_GROUPS, export_rrd, log_runs, source_names
from rina_logs.robots.model import load_robot
from rina_logs.run import LEGS, RobotInfo, Run, RunMeta, make_run, read_run

GEOM_BODIES = ["trunk"] + [f"{leg}_{part}" for leg in LEGS for part in ("hip", "thigh", "calf")]


@dataclass
class Entity:
    """What the .rrd holds for one entity path."""

    rows: int = 0
    static_rows: int = 0
    columns: dict[str, list[object]] = field(default_factory=lambda: defaultdict(list))


def read_rrd(path: Path) -> dict[str, Entity]:
    """Return every entity of the recording store with its temporal/static row counts and column values."""
    out: dict[str, Entity] = defaultdict(Entity)
    for chunk in RrdReader(str(path)).stream().to_chunks():
        ent = out[chunk.entity_path]
        if chunk.is_static:
            ent.static_rows += chunk.num_rows
        else:
            ent.rows += chunk.num_rows
        batch = chunk.to_record_batch()
        for name in batch.schema.names:
            ent.columns[name].extend(batch.column(name).to_pylist())
    return dict(out)


def blueprint_strings(path: Path) -> set[str]:
    """Return every string value stored in the file's blueprint (view and container names, contents)."""
    reader = RrdReader(str(path))
    stores = reader.blueprints()
    assert len(stores) == 1, "the recording must carry exactly one blueprint"
    found: set[str] = set()

    def walk(value: object) -> None:
        if isinstance(value, str):
            found.add(value)
        elif isinstance(value, list):
            for v in value:
                walk(v)

    for chunk in RrdReader(str(path)).stream(store=stores[0]).to_chunks():
        batch = chunk.to_record_batch()
        for name in batch.schema.names:
            walk(batch.column(name).to_pylist())
    return found


@pytest.fixture(scope="module")
def two_source_rrd(run_file: Path, raw_run_file: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Return a recording of the full synthetic Run and a raw one, with a diagnosis attached."""
    out = tmp_path_factory.mktemp("rrd")
    diag = out / "results.json"
    effects = [{"name": "payload", "mass_kg": 2.31}, {"name": "friction", "joint": "FR_hip"}]
    diag.write_text(json.dumps({"verdict": "payload on the trunk", "rmse_before": 1.2, "rmse_after": 0.4,
                                "effects": effects}))  # fmt: skip
    return export_rrd([read_run(run_file), read_run(raw_run_file)], out / "view.rrd", diagnosis=diag,
                      names=["full", "raw"])  # fmt: skip


@pytest.fixture(scope="module")
def entities(two_source_rrd: Path) -> dict[str, Entity]:
    """Return the recording's entities."""
    return read_rrd(two_source_rrd)


def test_every_timeline_entity_has_one_row_per_sample(entities: dict[str, Entity], run_file: Path) -> None:
    n = len(read_run(run_file))
    expected = [f"/full/legs/{leg}/{g}" for leg in LEGS for g in JOINT_GROUPS]
    expected += [f"/full/base_velocity/{axis}/{src}" for axis in ("vx", "vy", "wz") for src in ("cmd", "est", "gt")]
    expected += [f"/full/{kind}/{leg}" for kind in ("contacts", "foot_force") for leg in LEGS]
    expected += [f"/full/world/links/{body}" for body in GEOM_BODIES] + ["/full/world/feet", "/full/world/forces"]
    missing = [e for e in expected if e not in entities]
    assert not missing
    assert {e: entities[e].rows for e in expected} == dict.fromkeys(expected, n)
    # series names are declared once (static), the data itself is temporal
    assert entities["/full/legs/FR/res"].static_rows == 1
    assert entities["/full/legs/FR/res"].columns["SeriesLines:names"][0] == [
        "full res FR_hip", "full res FR_thigh", "full res FR_calf"]  # fmt: skip


def test_raw_run_logs_only_what_it_has(entities: dict[str, Entity], raw_run_file: Path) -> None:
    n = len(read_run(raw_run_file))
    raw = {e: v for e, v in entities.items() if e.startswith("/raw/")}
    assert raw["/raw/legs/RL/q"].rows == n and raw["/raw/legs/RL/tau_cmd"].rows == n
    for absent in ("a_act", "res", "yhat", "a_rina"):
        assert f"/raw/legs/RL/{absent}" not in raw
    assert "/raw/base_velocity/vx/est" not in raw and raw["/raw/base_velocity/vx/cmd"].rows == n
    assert "/raw/contacts/FR" not in raw  # no contact estimate in a raw log
    assert raw["/raw/foot_force/FR"].rows == n  # the foot sensors are there
    assert raw["/raw/world/links/trunk"].rows == n  # drawn from the IMU orientation alone
    assert raw["/raw/world/forces"].rows == n  # arrows from foot_force_<leg>


def test_values_round_trip(entities: dict[str, Entity], run_file: Path) -> None:
    run = read_run(run_file)
    q = np.array(entities["/full/legs/FL/q"].columns["Scalars:scalars"], dtype=float)
    np.testing.assert_allclose(q, run.table[["q_FL_hip", "q_FL_thigh", "q_FL_calf"]].to_numpy(), rtol=0, atol=1e-12)
    t = np.array(entities["/full/legs/FL/q"].columns["t"], dtype="timedelta64[ns]").astype(np.int64)
    np.testing.assert_array_equal(t, run.t_ns - run.t_ns[0])
    # the synthetic robot moves at 0.5 m/s along its own heading: the base-frame velocity is (0.5, 0)
    vx = np.array(entities["/full/base_velocity/vx/est"].columns["Scalars:scalars"], dtype=float).ravel()
    vy = np.array(entities["/full/base_velocity/vy/est"].columns["Scalars:scalars"], dtype=float).ravel()
    np.testing.assert_allclose(vx, 0.5, atol=1e-9)
    np.testing.assert_allclose(vy, 0.0, atol=1e-9)
    # contact-force arrows start at the feet and carry fhat (30 N up in stance) at 2 mm per N
    arrows = entities["/full/world/forces"].columns["Arrows3D:vectors"]
    assert len(arrows) == len(run) and all(len(row) == 4 for row in arrows)
    z = np.array([[v[2] for v in row] for row in arrows])
    np.testing.assert_allclose(z, 0.002 * run.table[[f"fhat_{leg}_z" for leg in LEGS]].to_numpy(), atol=1e-6)


def test_log_time_is_the_source_clock(entities: dict[str, Entity], raw_run_file: Path, tmp_path: Path) -> None:
    # one Run's clock is Unix time, the other's is not: log_time is then a duration on the source clock
    run = read_run(raw_run_file)
    stamps = np.array(entities["/raw/legs/FR/q"].columns["log_time"], dtype="timedelta64[ns]").astype(np.int64)
    np.testing.assert_array_equal(stamps, run.t_ns)
    # alone, the Unix-time Run gets a real timestamp timeline
    out = export_rrd([run], tmp_path / "raw.rrd")
    chunk = next(c for c in RrdReader(str(out)).stream().to_chunks() if c.entity_path == "/raw/legs/FR/q"
                 and not c.is_static)  # fmt: skip
    column = chunk.to_record_batch().column("log_time")
    assert str(column.type) == "timestamp[ns]"
    np.testing.assert_array_equal(column.cast("int64").to_numpy(), run.t_ns)


def test_robot_geometry_is_static(entities: dict[str, Entity]) -> None:
    shapes = {e: v for e, v in entities.items() if e.startswith("/full/world/links/") and e.count("/") == 5}
    kinds = {e.rsplit("/", 1)[1] for e in shapes}
    assert kinds == {"box", "cylinder", "capsule", "sphere", "payload"}
    assert all(v.rows == 0 and v.static_rows >= 1 for v in shapes.values())
    assert entities["/full/world/links/trunk/payload"].columns["Points3D:labels"] == [["payload 5lb-F, 2.27 kg"]]


def test_annotations(entities: dict[str, Entity]) -> None:
    info = entities["/full/info"].columns["TextDocument:text"][0][0]
    assert "declared payload: **5lb-F**, mass 2.27 kg" in info and "terrain: concrete" in info
    assert "position from est_pos, orientation from est_quat" in info
    raw_info = entities["/raw/info"].columns["TextDocument:text"][0][0]
    assert "declared payload: undeclared" in raw_info and "orientation from imu_quat" in raw_info
    events = [row[0] for row in entities["/full/events"].columns["TextLog:text"]]
    assert events[0] == "declared payload: 5lb-F, 2.27 kg" and any(e.startswith("stage estimate") for e in events)
    assert ["full + raw"] in entities["/__properties"].columns["RecordingInfo:name"]
    diag = entities["/diagnosis"].columns["TextDocument:text"][0][0]
    assert "- **verdict**: payload on the trunk" in diag and "- **rmse_after**: 0.4" in diag
    assert "| name | mass_kg | joint |\n|---|---|---|\n| payload | 2.31 |  |\n| friction |  | FR_hip |" in diag
    assert '"mass_kg": 2.31' in diag  # and the whole file, verbatim


def test_blueprint_names_the_views(two_source_rrd: Path) -> None:
    strings = blueprint_strings(two_source_rrd)
    for name in (
        "overview",
        "FR leg",
        "RL leg",
        "diagnosis",
        "full: robot",
        "raw: robot",
        "residual y = a_act − a_ex and compensation ŷ [N·m]",
        "vx: expected (cmd) vs actual, base frame",
    ):
        assert name in strings, name


def _rerun_cli() -> str | None:
    beside = Path(sys.executable).with_name("rerun")
    return str(beside) if beside.is_file() else shutil.which("rerun")


def test_rerun_rrd_verify_passes(two_source_rrd: Path) -> None:
    cli = _rerun_cli()
    if cli is None:
        pytest.skip("the rerun CLI (rerun-sdk's `rerun` executable) is not installed")
    env = dict(os.environ, RERUN_ANALYTICS="0")
    done = subprocess.run([cli, "rrd", "verify", str(two_source_rrd)], capture_output=True, text=True, env=env,
                          timeout=120, check=False)  # fmt: skip
    assert done.returncode == 0, done.stderr
    assert "verified without error" in done.stdout + done.stderr


def test_output_is_written_atomically_and_never_over_an_input(run_file: Path, tmp_path: Path) -> None:
    run = read_run(run_file)
    twin = tmp_path / "in.rrd"  # a Run whose own file name ends in .rrd: only the input guard can stop it
    shutil.copy(run_file, twin)
    with pytest.raises(OutputExists, match="refusing to overwrite an input Run"):
        export_rrd([read_run(twin)], twin, overwrite=True)
    target = tmp_path / "out.rrd"
    target.write_bytes(b"old")
    with pytest.raises(OutputExists, match=r": output exists$") as exc:  # the CLI adds "pass --force"
        export_rrd([run], target)
    assert exc.value.replaceable
    bad_diag = tmp_path / "results.json"
    bad_diag.write_text("{not json")
    with pytest.raises(SchemaError, match="diagnosis file is not JSON"):
        export_rrd([run], target, diagnosis=bad_diag, overwrite=True)
    assert target.read_bytes() == b"old"  # a failed export leaves the old file untouched and no temp file
    assert sorted(p.name for p in tmp_path.iterdir()) == ["in.rrd", "out.rrd", "results.json"]
    with pytest.raises(ConfigError, match=r"must end in \.rrd, got 'out.txt'"):
        export_rrd([run], tmp_path / "out.txt")
    export_rrd([run], target, overwrite=True)
    assert read_rrd(target)["/trot/legs/FR/q"].rows == len(run)
    assert target.stat().st_mode & 0o644 == 0o644  # an ordinary file, not mkstemp's private one


def test_source_name_rules(run_file: Path) -> None:
    run = read_run(run_file)
    assert source_names([run, run]) == ["trot", "trot_2"]
    assert source_names([run], ["field log #1"]) == ["field_log_1"]
    with pytest.raises(ConfigError, match="got 1 name"):
        source_names([run, run], ["a"])
    with pytest.raises(ConfigError, match="repeated: \\['a'\\]"):
        source_names([run, run], ["a", "a"])
    with pytest.raises(ConfigError, match="reserved"):
        source_names([run], ["diagnosis"])


def test_flagged_nonfinite_pose_rows_are_drawn_level(run_file: Path, tmp_path: Path) -> None:
    run = read_run(run_file)
    quat = run.array("est_quat").copy()
    quat[10:15] = np.nan
    broken = run.with_group("est_quat", quat).flag_nonfinite()
    out = export_rrd([broken], tmp_path / "nan.rrd", names=["nan"])
    got = read_rrd(out)
    assert got["/nan/world/links/trunk"].rows == len(run)
    info = got["/nan/info"].columns["TextDocument:text"][0][0]
    assert "5 row(s) without a finite pose drawn level at the origin" in info
    events = [row[0] for row in got["/nan/events"].columns["TextLog:text"]]
    assert "column est_quat_w holds 5 non-finite value(s)" in events


def test_joints_the_model_lacks_keep_their_timelines(tmp_path: Path) -> None:
    """A Run whose joints the robot model does not have: timelines under legs/other, no 3D, and a note saying why."""
    joints = ["FR_hip", "FR_thigh", "FR_calf", "tail_yaw"]
    meta = RunMeta(robot=RobotInfo(name="go1-tail", joint_names=joints))
    t_ns = np.arange(50, dtype=np.int64) * 2_000_000
    values = {f"{g}_{j}": np.linspace(0.0, 1.0, 50) for g in ("q", "dq") for j in joints}
    run = make_run(t_ns, values, meta)
    got = read_rrd(export_rrd([run], tmp_path / "tail.rrd", names=["tail"]))
    assert got["/tail/legs/other/q"].rows == 50 and got["/tail/legs/FR/dq"].rows == 50
    assert got["/tail/legs/other/q"].columns["SeriesLines:names"][0] == ["q tail_yaw"]
    assert not any(e.startswith("/tail/world") for e in got)
    info = got["/tail/info"].columns["TextDocument:text"][0][0]
    assert "3D view: not drawn: " in info and "model has no joint 'tail_yaw_joint'" in info
    assert "other leg" in blueprint_strings(tmp_path / "tail.rrd")


def _views(node: object) -> list[object]:
    """Return every view below a blueprint container (depth first)."""
    found: list[object] = []
    for child in getattr(node, "contents", []) or []:
        if isinstance(child, rrb.View):
            found.append(child)
        else:
            found += _views(child)
    return found


def _overview_views(runs: list[Run]) -> dict[str, rrb.View]:
    rec = rr.RecordingStream("rina-logs-test")
    rec.memory_recording()
    blueprint = log_runs(rec, runs, names=[f"run{i}" for i in range(len(runs))], robot=load_robot())
    tabs = blueprint.root_container
    overview = tabs.contents[0]
    return {str(v.name): v for v in _views(overview)}


def test_legends_shown_for_one_run_hidden_when_runs_overlay(run_file: Path) -> None:
    """Four Runs overlaid draw 12 lines per velocity plot: a legend that size would hide half the plot."""
    vx = "vx: expected (cmd) vs actual, base frame"
    one = _overview_views([read_run(run_file)])
    four = _overview_views([read_run(run_file)] * 4)
    legend_one = one[vx].properties["PlotLegend"]
    legend_four = four[vx].properties["PlotLegend"]
    assert legend_one.visible is not None and legend_one.visible.as_arrow_array().to_pylist() == [True]
    assert legend_four.visible is not None and legend_four.visible.as_arrow_array().to_pylist() == [False]


def test_3d_camera_frames_and_tracks_the_base(run_file: Path) -> None:
    """The 3D view starts a couple of metres from the robot's first pose, looking at it, following its base."""
    run = read_run(run_file)
    eye = _overview_views([run])["run0: robot"].properties["EyeControls3D"]
    start = run.array("est_pos" if run.has("est_pos") else "gt_pos")[0]
    position = np.asarray(eye.position.as_arrow_array().to_pylist()[0])
    target = np.asarray(eye.look_target.as_arrow_array().to_pylist()[0])
    assert np.allclose(target, start, atol=1e-6)
    assert 1.0 < np.linalg.norm(position - start) < 2.5  # the whole robot (0.6 m long) fits, nothing is tiny
    assert eye.tracking_entity.as_arrow_array().to_pylist() == ["/run0/world/links/trunk"]
