"""The canonical Run: schema validation, metadata round trip, atomic and non-destructive writes."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd
import pyarrow.parquet as pq
import pytest

from rina_logs.errors import OutputExists, RinaLogsError, SchemaError
from rina_logs.run import (
    JOINT_NAMES,
    GapInfo,
    PayloadInfo,
    Run,
    RunMeta,
    SourceInfo,
    StageInfo,
    columns,
    make_run,
    read_run,
    schema_unit,
    write_run,
)


def _run(n: int = 50, **extra: np.ndarray) -> Run:
    rng = np.random.default_rng(0)
    values = {c: rng.normal(size=n) for c in columns("q") + columns("dq") + columns("tau_cmd")}
    values.update(extra)
    meta = RunMeta(payload=PayloadInfo("5C", 2.27, [0.0, 0.0, 0.05]), terrain="concrete", sample_rate_hz=500.0)
    meta.sources.append(SourceInfo("a.mcap", "ab" * 32, "mcap", ["/joint_states"], {"/joint_states": n}))
    meta.gaps.append(GapInfo("/imu", 10, 20, 3))
    return make_run(np.arange(n, dtype=np.int64) * 2_000_000 + 10**18, values, meta)


def test_round_trip_keeps_values_and_metadata(tmp_path: Path) -> None:
    run = _run().with_columns({}, stage=StageInfo("import", {"preset": "ros2-standard"}))
    out = write_run(run, tmp_path / "r.parquet")
    back = read_run(out)
    pd.testing.assert_frame_equal(back.table, run.table)
    assert back.meta.payload == run.meta.payload and back.meta.payload.declared
    assert back.meta.gaps[0].missing_samples == 3
    assert back.meta.stage("import") is not None and back.meta.stage("import").params["preset"] == "ros2-standard"
    assert back.t[1] == pytest.approx(0.002)
    # readable by plain pandas/pyarrow, metadata under the 'rina_logs' key
    assert b"rina_logs" in pq.read_schema(out).metadata
    assert list(pd.read_parquet(out).columns[:2]) == ["t_ns", "t"]


def test_undeclared_payload_by_default() -> None:
    assert not RunMeta().payload.declared and RunMeta().payload.label == "undeclared"


@pytest.mark.parametrize(
    ("mutate", "message"),
    [
        (lambda t: t.__setitem__("t_ns", t["t_ns"].to_numpy()[::-1].copy()), r"'t_ns': time goes backwards at row 1"),
        (
            lambda t: t.__setitem__("t_ns", np.r_[t["t_ns"].to_numpy()[:2], t["t_ns"].to_numpy()[1:-1]]),
            r"'t_ns': duplicate timestamp at row 2",
        ),
        (lambda t: t.__delitem__("q_RL_calf"), r"joint position column\(s\) \['q_RL_calf'\] missing"),
        (
            lambda t: t.__setitem__("dq_FR_hip", np.r_[np.zeros(7), np.nan, np.zeros(42)]),
            r"column 'dq_FR_hip': non-finite value nan at row 7",
        ),
        (
            lambda t: t.__setitem__("tau_cmd_FL_hip", np.r_[np.inf, np.zeros(49)]),
            r"'tau_cmd_FL_hip': non-finite value inf",
        ),
    ],
)
def test_validation_names_column_and_first_bad_value(tmp_path: Path, mutate, message: str) -> None:  # type: ignore[no-untyped-def]
    run = _run()
    mutate(run.table)
    with pytest.raises(SchemaError, match=message) as info:
        write_run(run, tmp_path / "bad.parquet")
    assert str(tmp_path / "bad.parquet") in str(info.value)
    assert not (tmp_path / "bad.parquet").exists()


def test_flagged_nonfinite_is_allowed(tmp_path: Path) -> None:
    run = _run(dq_FR_hip=np.r_[np.zeros(7), np.nan, np.zeros(42)]).flag_nonfinite()
    assert run.meta.nonfinite == {"dq_FR_hip": 1}
    assert np.isnan(read_run(write_run(run, tmp_path / "r.parquet")).array("dq")[7, 0])


def test_declared_units_are_checked(tmp_path: Path) -> None:
    run = _run()
    run.meta.units["q_FR_hip"] = "deg"
    with pytest.raises(SchemaError, match=r"'q_FR_hip' declares unit 'deg', the schema says 'rad'"):
        write_run(run, tmp_path / "r.parquet")
    with pytest.raises(SchemaError, match=r"column 'mystery' is not in the schema; give its unit"):
        make_run([0, 1], {"mystery": [1.0, 2.0]})
    assert schema_unit("rfree_base_fx") == "N|N*m" and schema_unit("fhat_FR_z") == "N"


def test_never_overwrites_input_or_existing_output(tmp_path: Path) -> None:
    first = write_run(_run(), tmp_path / "r.parquet")
    before = first.read_bytes()
    with pytest.raises(OutputExists, match="output exists"):
        write_run(_run(), first)
    with pytest.raises(OutputExists, match="refusing to overwrite an input"):
        write_run(read_run(first), first, overwrite=True)
    assert first.read_bytes() == before
    write_run(_run(60), first, overwrite=True)
    assert len(read_run(first)) == 60
    assert [p.name for p in tmp_path.iterdir()] == ["r.parquet"]  # no temp files left behind


def test_read_errors_are_typed(tmp_path: Path) -> None:
    bad = tmp_path / "x.parquet"
    bad.write_bytes(b"PAR1 not really")
    with pytest.raises(RinaLogsError, match="not a readable Parquet file"):
        read_run(bad)
    plain = tmp_path / "plain.parquet"
    pd.DataFrame({"a": [1]}).to_parquet(plain)
    with pytest.raises(SchemaError, match="no 'rina_logs' metadata"):
        read_run(plain)
    with pytest.raises(SchemaError, match="no such Run file"):
        read_run(tmp_path / "missing.parquet")


def test_metadata_unknown_keys_are_rejected() -> None:
    with pytest.raises(SchemaError, match=r"metadata: unknown key\(s\) \['bogus'\]"):
        RunMeta.from_json('{"bogus": 1}')


def test_array_and_with_group_shapes() -> None:
    run = _run()
    assert run.array("q").shape == (50, len(JOINT_NAMES))
    new = run.with_group("res", np.ones((50, 12)), stage=StageInfo("dynamics"))
    assert new.has("res") and not run.has("res") and new.meta.units["res_FR_hip"] == "N*m"
    with pytest.raises(SchemaError, match=r"needs shape \(N, 12\)"):
        run.with_group("res", np.ones((50, 3)))
