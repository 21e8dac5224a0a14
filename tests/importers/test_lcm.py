"""LCM logs: fingerprints and codec against lcm-gen, the twin's LCM log against its MCAP log, damage, bad input."""

from __future__ import annotations

import json
import struct
import warnings
from pathlib import Path

import numpy as np
import pytest

from rina_logs.cli import main
from rina_logs.errors import ConfigError, CorruptLog, DamagedLogWarning, MissingTopic, UnsupportedFormat
from rina_logs.importers.base import detect_importer
from rina_logs.importers.lcm_schema import MessageCodec, TypeRegistry, parse_lcm, type_registry
from rina_logs.importers.pipeline import import_log, summarize_log
from rina_logs.importers.presets import get_preset
from rina_logs.replay.twin.writers import write_log
from rina_logs.run import Run, read_run

from .conftest import synthetic_streams
from .lcm_helpers import BUNDLED, lcm_gen_classes, write_events

RTOL = ATOL = 1e-6  # Cheetah types hold float32


# --- types: fingerprints and codec ---------------------------------------------------------------------------


def test_bundled_fingerprints_equal_lcm_gen(tmp_path: Path) -> None:
    reg = type_registry()
    gen = lcm_gen_classes(tmp_path, *sorted(BUNDLED.glob("*.lcm")))
    assert len(reg.structs) == len(gen) == 9
    for s in reg.structs.values():
        assert reg.fingerprint(s) == gen[s.name]._get_hash_recursive([]), s.full_name


def test_general_types_decode_what_lcm_gen_encodes(tmp_path: Path) -> None:
    text = """
    package rina_lcm_test_demo;  // nested structs, variable and 2-D arrays, strings, booleans, bytes, constants
    struct inner_t { int8_t a; string name; }
    struct outer_t {
        int64_t utime;
        const int32_t K = 3;
        inner_t items[3];
        int32_t n;
        double v[n];
        int16_t grid[2][n];
        boolean ok;
        byte raw[4];
        float x, y[2];  /* two members in one line */
    }
    """
    f = tmp_path / "demo.lcm"
    f.write_text(text)
    reg = TypeRegistry()
    reg.add_file(f)
    gen = lcm_gen_classes(tmp_path, f, dotted=True)
    outer, inner = gen["outer_t"], gen["inner_t"]
    assert reg.fingerprint(reg.structs["rina_lcm_test_demo.outer_t"]) == outer._get_hash_recursive([])
    msg = outer()
    msg.utime, msg.n, msg.v, msg.grid = -5, 2, [1.25, -2.5], [[1, -2], [3, 4]]
    msg.items = [inner() for _ in range(3)]
    msg.items[1].a, msg.items[1].name = -7, "FR_calf"
    msg.ok, msg.raw, msg.x, msg.y = True, b"\x00\x01\xfe\xff", 0.5, [1.5, 2.5]
    codec = MessageCodec(reg, reg.structs["rina_lcm_test_demo.outer_t"])
    got = codec.decode(msg.encode())
    assert got["utime"] == -5 and got["v"] == (1.25, -2.5) and got["grid"] == ((1, -2), (3, 4))
    assert got["items"][1] == {"a": -7, "name": "FR_calf"} and got["ok"] is True
    assert got["raw"] == (0, 1, 254, 255) and got["x"] == 0.5 and got["y"] == (1.5, 2.5)
    assert codec.encode(got) == msg.encode()  # our encoder writes the same bytes as lcm-gen's


def test_damaged_message_bytes_raise_before_expanding(tmp_path: Path) -> None:
    f = tmp_path / "v.lcm"
    f.write_text("struct v_t { int32_t n; double v[n]; string s; }")
    reg = TypeRegistry()
    reg.add_file(f)
    codec = MessageCodec(reg, reg.structs["v_t"])
    good = codec.encode({"n": 2, "v": [1.0, 2.0], "s": "ok"})
    assert codec.decode(good) == {"n": 2, "v": (1.0, 2.0), "s": "ok"}
    huge = good[:8] + struct.pack(">i", 2**31 - 1) + good[12:]  # a length far past the message end
    with pytest.raises(CorruptLog, match=r"v_t\.v: 2147483647 elements need 17179869176 bytes, 23 left"):
        codec.decode(huge)
    with pytest.raises(CorruptLog, match=r"v_t\.v: negative array length \[-1\]"):
        codec.decode(good[:8] + struct.pack(">i", -1) + good[12:])
    with pytest.raises(CorruptLog, match="fingerprint 0x0000000000000000 is not the type's"):
        codec.decode(bytes(8) + good[8:])
    with pytest.raises(CorruptLog, match="3 bytes left over"):
        codec.decode(good + b"abc")


@pytest.mark.parametrize(("text", "message"), [
    ("struct a_t { float q[12] }", r"bad\.lcm: struct a_t: member 'float q\[12\]' must end with ';'"),
    ("struct a_t { float q[12]; } junk", r"bad\.lcm: expected 'struct NAME \{ \.\.\. \}', found 'junk'"),
    ("struct a_t { float q[n]; }", r"bad\.lcm: struct a_t\.q: array size 'n' must be a number or an earlier integer"),
    ("struct a_t { float q[0]; }", r"struct a_t\.q: array size 0 must be in 1\.\.16777216"),
    ("struct a_t { float q; double q; }", "struct a_t: member 'q' is declared twice"),
    ("struct a_t { float; }", r"struct a_t: cannot parse member 'float'"),
    ("package p;", r"bad\.lcm: defines no struct"),
    ("struct a_t { b_t inner; }", r"struct a_t: member type 'b_t' is not defined in any type file"),
])  # fmt: skip
def test_bad_type_file_is_one_error_naming_file_and_member(tmp_path: Path, text: str, message: str) -> None:
    folder = tmp_path / "types"
    folder.mkdir()
    (folder / "bad.lcm").write_text(text)
    with pytest.raises(ConfigError, match=message):
        type_registry([str(folder)]).by_fingerprint()


def test_parse_keeps_member_order_and_dims() -> None:
    (s,) = parse_lcm("struct m_t { int32_t n; float a[3][n]; }")
    assert [(m.name, m.type, m.dims) for m in s.members] == [("n", "int32_t", ()), ("a", "float", (3, "n"))]


# --- the twin's LCM log against the same run's MCAP log ------------------------------------------------------


def _compare_to_mcap(mcap_run: Run, lcm_run: Run) -> set[str]:
    """Assert every column of the MCAP import is in the LCM import with equal values; return the extra columns."""
    tm, tl = mcap_run.table, lcm_run.table
    assert len(tm) == len(tl) > 0
    np.testing.assert_array_equal(mcap_run.t_ns, lcm_run.t_ns)
    missing = set(tm.columns) - set(tl.columns)
    assert not missing
    for c in tm.columns:
        np.testing.assert_allclose(tl[c].to_numpy(), tm[c].to_numpy(), equal_nan=True, err_msg=c, rtol=RTOL, atol=ATOL)
    return set(tl.columns) - set(tm.columns)


def test_twin_lcm_log_imports_equal_to_its_mcap_log(tmp_path: Path) -> None:
    from rina_logs.replay.twin.scenarios import get_scenario
    from rina_logs.replay.twin.sim import simulate

    log = simulate(get_scenario("5lb"), duration=1.0)
    mcap, lcm_path = log.write(tmp_path / "walk.mcap"), log.write(tmp_path / "walk.lcm")
    run_m = import_log(mcap, get_preset("ros2-standard"))
    run_l = import_log(lcm_path, get_preset("cheetah-lcm"))
    extra = _compare_to_mcap(run_m, run_l)
    # the command's parts are kept: the twin commands torque, so tau_ff is tau_cmd and every gain is zero
    assert {c.split("_FR")[0].split("_FL")[0].split("_RR")[0].split("_RL")[0] for c in extra} == {
        "tau_ff",
        "q_des",
        "dq_des",
        "kp",
        "kd",
        "f_cart",
        "tau_cart",
    }
    np.testing.assert_allclose(run_l.table["tau_ff_FR_calf"], run_m.table["tau_cmd_FR_calf"], rtol=RTOL, atol=ATOL)
    assert float(np.abs(run_l.table.filter(like="kp_").to_numpy()).max()) == 0.0
    assert run_l.meta.payload == run_m.meta.payload and run_l.meta.terrain == run_m.meta.terrain
    assert run_l.meta.effects == run_m.meta.effects
    assert run_l.meta.sources[0].format == "lcm" and run_l.meta.stage("import").params["format"] == "lcm"
    assert "damaged_source" not in run_l.meta.stage("import").params


def test_twin_cli_writes_lcm_and_import_picks_cheetah_lcm(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "walk.lcm"
    assert main(["twin", "run", "--scenario", "mount", "--duration", "0.5", "--no-progress", "--out", str(out)]) == 0
    assert detect_importer(out) == "lcm"
    capsys.readouterr()
    assert main(["import", str(out), "--out", str(tmp_path / "runs")]) == 0  # no --preset: LCM -> cheetah-lcm
    run = read_run(tmp_path / "runs" / "walk.parquet")
    assert run.meta.topic_map["name"] == "cheetah-lcm" and len(run.table) == 250
    assert np.isfinite(run.table["gt_linvel_x"]).all() and np.isfinite(run.table["imu_acc_z"]).all()


def test_lcmlog_names_and_magic_are_detected(tmp_path: Path) -> None:
    s = synthetic_streams()
    write_log(tmp_path / "a.lcm", s)
    data = (tmp_path / "a.lcm").read_bytes()
    (tmp_path / "lcmlog-2026-12-17.00").write_bytes(data)  # lcm-logger's own names
    (tmp_path / "recording").write_bytes(data)  # no extension: sniffed by the sync word
    for name in ("lcmlog-2026-12-17.00", "recording"):
        assert detect_importer(tmp_path / name) == "lcm"
        assert len(import_log(tmp_path / name, get_preset("cheetah-lcm")).table) == len(s.joint_t_ns)
    summary = summarize_log(tmp_path / "a.lcm")
    assert summary.format == "lcm" and summary.topic("leg_control_data").msgtype == "leg_control_data_lcmt"
    assert summary.topic("leg_control_data").count == len(s.joint_t_ns)


# --- damage ---------------------------------------------------------------------------------------------------


def test_truncated_log_keeps_its_valid_prefix(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    s = synthetic_streams(seconds=2.0, rate_hz=500.0)
    full = write_log(tmp_path / "full.lcm", s)
    data = full.read_bytes()
    cut = tmp_path / "cut.lcm"
    cut.write_bytes(data[: len(data) // 2])
    whole = import_log(full, get_preset("cheetah-lcm"))
    expected = rf"cut\.lcm: damaged: event framing breaks at byte \d+ of {len(data) // 2}"
    with pytest.warns(DamagedLogWarning, match=expected):
        run = import_log(cut, get_preset("cheetah-lcm"))
    kept = len(run.table) / len(whole.table)
    assert kept >= 0.45
    n = len(run.table)
    np.testing.assert_array_equal(run.table["q_FR_hip"], whole.table["q_FR_hip"][:n])  # what is kept is exact
    damaged = run.meta.stage("import").params["damaged_source"]
    assert damaged["file_size"] == len(data) // 2 and damaged["events_recovered"] > 0
    assert any(note.startswith("damaged: event framing breaks") for note in run.meta.notes)
    assert cut.read_bytes() == data[: len(data) // 2]  # input never modified
    capsys.readouterr()
    assert main(["import", str(cut), "--out", str(tmp_path / "runs")]) == 0
    err = capsys.readouterr().err
    assert err.startswith(f"warning: {cut}: damaged: event framing breaks at byte") and "events recovered" in err


def test_broken_event_header_keeps_the_events_before_it(tmp_path: Path) -> None:
    good = write_log(tmp_path / "good.lcm", synthetic_streams(seconds=1.0, rate_hz=500.0))
    data = bytearray(good.read_bytes())
    at = len(data) * 6 // 10
    at = data.index(b"\xed\xa1\xda\x01", at)  # an event's start: break its channel length
    data[at + 20 : at + 24] = struct.pack(">i", 1 << 30)
    bad = tmp_path / "bad.lcm"
    bad.write_bytes(bytes(data))
    with pytest.warns(DamagedLogWarning, match=rf"framing breaks at byte {at} of {len(data)}"):
        run = import_log(bad, get_preset("cheetah-lcm"))
    assert 0.55 <= len(run.table) / 500 <= 0.65


def test_events_that_do_not_fit_their_type_are_dropped_and_counted(tmp_path: Path) -> None:
    good = write_log(tmp_path / "good.lcm", synthetic_streams(seconds=0.4, rate_hz=250.0))
    import lcm

    events = [(e.timestamp, e.channel, bytes(e.data)) for e in lcm.EventLog(str(good), "r")]
    k = [i for i, e in enumerate(events) if e[1] == "leg_control_data"][40]
    events[k] = (events[k][0], events[k][1], events[k][2][:-4])  # four bytes short of its type
    bad = write_events(tmp_path / "short.lcm", events)
    with pytest.warns(DamagedLogWarning, match=r"channel 'leg_control_data': 1 event\(s\) do not decode as their type"):
        run = import_log(bad, get_preset("cheetah-lcm"))
    assert len(run.table) == 100 - 1
    assert run.meta.stage("import").params["damaged_source"]["undecodable_events"] == {"leg_control_data": 1}


def test_not_an_lcm_log_and_empty_log_are_one_line_errors(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    fake = tmp_path / "fake.lcm"
    fake.write_bytes(b"#ROSBAG V2.0\n" + bytes(64))
    with pytest.raises(
        UnsupportedFormat,
        match=r"fake\.lcm: not an LCM log: first bytes b'#ROSBAG ', expected the "
        r"LCM sync word eda1da01",
    ):
        import_log(fake, get_preset("cheetah-lcm"))
    only_header = tmp_path / "stub.lcm"
    only_header.write_bytes(b"\xed\xa1\xda\x01" + bytes(10))
    with pytest.raises(CorruptLog, match=r"stub\.lcm: no readable LCM event \(14 bytes\)"):
        import_log(only_header, get_preset("cheetah-lcm"))
    assert main(["import", str(fake), str(only_header), "--out", str(tmp_path / "runs")]) == 2
    lines = capsys.readouterr().err.strip().splitlines()
    assert len(lines) == 2 and all(line.startswith("error: ") for line in lines)


def test_unknown_fingerprint_names_it_and_user_types_decode_it(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    types = tmp_path / "types"
    types.mkdir()
    (types / "my_leg_t.lcm").write_text("package lab;\nstruct my_leg_t { int64_t utime; double q[12]; "
                                        "double qd[12]; double tau[12]; }\n")  # fmt: skip
    reg = TypeRegistry()
    reg.add_dir(types)
    codec = MessageCodec(reg, reg.structs["lab.my_leg_t"])
    events = []
    for k in range(50):
        q = [0.01 * k + j for j in range(12)]
        events.append((1_000_000 + 2000 * k, "leg_control_data",
                       codec.encode({"utime": k, "q": q, "qd": [0.5] * 12, "tau": [-1.0] * 12})))  # fmt: skip
    log = write_events(tmp_path / "lab.lcm", events)
    tmap = tmp_path / "lab.toml"
    tmap.write_text(
        'name = "lab"\nclock = "legs"\nmsg_dirs = ["types"]\n'
        '[topics.legs]\ntopic = "leg_control_data"\nstamp = "log"\nq = "q"\ndq = "qd"\ntau_meas = "tau"\n'
    )
    with pytest.raises(
        MissingTopic,
        match=r"lab\.lcm: topic 'leg_control_data' cannot be decoded: unknown LCM "
        r"fingerprint 0x[0-9a-f]{16}: .*--lcm-types",
    ):
        import_log(log, get_preset("cheetah-lcm"))
    assert main(["import", str(log), "--out", str(tmp_path / "r1")]) == 2
    assert capsys.readouterr().err.count("\n") == 1
    assert main(["import", str(log), "--map", str(tmap), "--out", str(tmp_path / "r2")]) == 0
    run = read_run(tmp_path / "r2" / "lab.parquet")
    np.testing.assert_array_equal(run.table["q_FL_hip"], [0.01 * k + 3 for k in range(50)])
    assert main(["import", str(log), "--out", str(tmp_path / "r3"), "--lcm-types", str(tmp_path / "nope")]) == 2
    assert "nope: LCM type folder not found (--lcm-types)" in capsys.readouterr().err


def test_inspect_takes_lcm_types_like_import(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    types = tmp_path / "types"
    types.mkdir()
    (types / "my_imu_t.lcm").write_text("package lab;\nstruct my_imu_t { int64_t utime; float acc[3]; }\n")
    reg = TypeRegistry()
    reg.add_dir(types)
    codec = MessageCodec(reg, reg.structs["lab.my_imu_t"])
    events = [(1_000_000 + 4000 * k, "imu", codec.encode({"utime": k, "acc": [0.0, 0.0, 9.81]})) for k in range(30)]
    log = write_events(tmp_path / "imu.lcm", events)
    assert main(["inspect", str(log), "--json"]) == 0
    (topic,) = json.loads(capsys.readouterr().out)["topics"]
    assert topic["type"].startswith("(fingerprint 0x") and "unknown LCM fingerprint" in topic["skipped"]
    assert main(["inspect", str(log), "--json", "--lcm-types", str(types)]) == 0
    (topic,) = json.loads(capsys.readouterr().out)["topics"]
    assert topic["type"] == "lab.my_imu_t" and topic["skipped"] is None and topic["count"] == 30
    assert topic["rate_hz"] == pytest.approx(250.0, rel=1e-3)
    assert main(["inspect", str(log), "--lcm-types", str(tmp_path / "nope")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "nope: LCM type folder not found" in err


def test_inspect_of_a_raw_log_does_not_load_pinocchio(tmp_path: Path) -> None:
    """The cartesian-PD Jacobians import pinocchio only when a log needs them (inspect start-up, issue 15)."""
    import subprocess
    import sys

    log = write_log(tmp_path / "a.lcm", synthetic_streams())
    probe = ("import sys\nfrom rina_logs.cli import main\nassert main(['inspect', sys.argv[1]]) == 0\n"
             "print('pinocchio' in sys.modules)")  # fmt: skip
    out = subprocess.run(
        [sys.executable, "-c", probe, str(log)], capture_output=True, text=True, check=True, timeout=120
    )
    assert out.stdout.strip().splitlines()[-1] == "False"


def test_bad_lcm_types_flag_is_one_line(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    types = tmp_path / "types"
    types.mkdir()
    (types / "x.lcm").write_text("struct x_t { float q[k]; }")
    write_log(tmp_path / "a.lcm", synthetic_streams())
    assert main(["import", str(tmp_path / "a.lcm"), "--out", str(tmp_path / "r"), "--lcm-types", str(types)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "x.lcm: struct x_t.q: array size 'k' must be a number" in err


def test_warnings_do_not_fire_on_a_clean_log(tmp_path: Path) -> None:
    path = write_log(tmp_path / "a.lcm", synthetic_streams())
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        run = import_log(path, get_preset("cheetah-lcm"))
    assert not any(n.startswith("damaged") for n in run.meta.notes)


# --- hostile bytes ----------------------------------------------------------------------------------------------


def _hostile_codec(tmp_path: Path) -> MessageCodec:
    f = tmp_path / "h.lcm"
    f.write_text(
        "package h; struct in_t { string s; int16_t n; byte b[n]; }\n"
        "struct h_t { int32_t n; in_t items[n]; double v[n][2]; boolean ok; }"
    )
    reg = TypeRegistry()
    reg.add_file(f)
    return MessageCodec(reg, reg.structs["h.h_t"])


def test_random_message_bytes_decode_or_raise_corrupt_log(tmp_path: Path) -> None:
    from hypothesis import HealthCheck, given, settings
    from hypothesis import strategies as st

    codec = _hostile_codec(tmp_path)
    fp = codec.encode({"n": 0, "items": [], "v": [], "ok": False})[:8]

    @settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
    @given(st.binary(max_size=96))
    def check(body: bytes) -> None:
        try:
            msg = codec.decode(fp + body)
        except CorruptLog as err:
            assert str(err).startswith("h_t")  # a one-line reason naming the type
            return
        assert codec.encode(msg) == fp + body  # what decodes re-encodes to the same bytes

    check()


def test_random_byte_flips_in_a_log_keep_a_prefix_or_fail_in_one_line(tmp_path: Path) -> None:
    good = write_log(tmp_path / "good.lcm", synthetic_streams(seconds=0.2, rate_hz=250.0)).read_bytes()
    rng = np.random.default_rng(3)
    outcomes = {"clean": 0, "damaged": 0, "error": 0}
    for i in range(25):
        data = bytearray(good)
        for at in rng.integers(0, len(data), 3):
            data[at] ^= int(rng.integers(1, 256))
        path = tmp_path / f"flip{i}.lcm"
        path.write_bytes(bytes(data))
        try:
            with warnings.catch_warnings(record=True) as caught:
                warnings.simplefilter("always")
                run = import_log(path, get_preset("cheetah-lcm"))
        except (CorruptLog, MissingTopic, UnsupportedFormat) as err:
            assert "\n" not in str(err) and str(path) in str(err)
            outcomes["error"] += 1
            continue
        damaged = any(issubclass(w.category, DamagedLogWarning) for w in caught)
        outcomes["damaged" if damaged else "clean"] += 1
        assert len(run.table) <= 50
    assert outcomes["damaged"] + outcomes["error"] > 0


def test_python_api_reads_an_lcm_log_with_its_own_preset(tmp_path: Path) -> None:
    import rina_logs as rl

    folder = tmp_path / "logs"
    folder.mkdir()
    s = synthetic_streams()
    write_log(folder / "lcmlog-2026-12-17.00", s, fmt="lcm")
    (run,) = rl.import_logs(folder)  # a folder of lcm-logger files, no preset named
    assert run.meta.topic_map["name"] == "cheetah-lcm" and len(run.table) == len(s.joint_t_ns)
