"""CSV through a column map: header names, indices (headerless), prefixes (`rostopic echo -p`), time units."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from rina_logs.errors import ConfigError, CorruptLog, MissingField
from rina_logs.importers.pipeline import import_log
from rina_logs.importers.presets import get_preset
from rina_logs.importers.topicmap import load_topic_map
from rina_logs.run import JOINT_NAMES

T0 = 1_500_000_000_000_000_000
N = 30


def _rostopic_csv(path: Path, order: list[int], q: np.ndarray, tau: np.ndarray, t: np.ndarray) -> None:
    cols: dict[str, object] = {"%time": t, "field.header.seq": np.arange(N), "field.header.stamp": t,
                               "field.header.frame_id": ["base"] * N}  # fmt: skip
    for k, j in enumerate(order):
        cols[f"field.name{k}"] = [f"{JOINT_NAMES[j]}_joint"] * N
    for k, j in enumerate(order):
        cols[f"field.position{k}"] = q[:, j]
    for k, j in enumerate(order):
        cols[f"field.effort{k}"] = tau[:, j]
    meta = {"payload": {"label": "none", "mass_kg": 0.0, "offset_m": [0, 0, 0]}, "terrain": "concrete"}
    with open(path, "w") as fh:
        fh.write(f"# rina_logs: {json.dumps(meta)}\n")
        pd.DataFrame(cols).to_csv(fh, index=False, float_format="%.17g")


ROSTOPIC_MAP = """
name = "rostopic-echo-p"
clock = "joints"
[csv]
time = "%time"
time_unit = "ns"
[topics.joints]
names = "field.name"
q = "field.position"
tau_meas = "field.effort"
"""


def test_rostopic_echo_p_layout_maps_joints_by_name(tmp_path: Path) -> None:
    rng = np.random.default_rng(0)
    q, tau = rng.normal(0, 1, (N, 12)), rng.normal(0, 1, (N, 12))
    t = T0 + np.arange(N, dtype=np.int64) * 2_000_000
    order = list(rng.permutation(12))
    _rostopic_csv(tmp_path / "echo.csv", order, q, tau, t)
    (tmp_path / "map.toml").write_text(ROSTOPIC_MAP)
    run = import_log(tmp_path / "echo.csv", load_topic_map(tmp_path / "map.toml"))
    np.testing.assert_array_equal(run.t_ns, t)
    np.testing.assert_array_equal(run.array("q"), q)
    np.testing.assert_array_equal(run.array("tau_meas"), tau)
    assert run.meta.terrain == "concrete" and run.meta.payload.mass_kg == 0.0


@pytest.mark.parametrize(("unit", "scale"), [("s", 1e9), ("ms", 1e6)])
def test_headerless_csv_by_index_with_time_unit(tmp_path: Path, unit: str, scale: float) -> None:
    rng = np.random.default_rng(1)
    q = rng.normal(0, 1, (N, 12))
    t_ns = np.arange(N, dtype=np.int64) * 4_000_000 + 1_000_000_000
    table = np.hstack([(t_ns / scale)[:, None], q])
    np.savetxt(tmp_path / "bare.csv", table, delimiter=";", fmt="%.17g")
    cols = ", ".join(f'"{i + 1}"' for i in range(12))
    (tmp_path / "map.toml").write_text(
        f'clock = "j"\n[csv]\ntime = 0\ntime_unit = "{unit}"\nheader = false\ndelimiter = ";"\n'
        f"[topics.j]\nq = [{cols}]\n"
    )
    run = import_log(tmp_path / "bare.csv", load_topic_map(tmp_path / "map.toml"))
    np.testing.assert_array_equal(run.t_ns, t_ns)
    np.testing.assert_array_equal(run.array("q"), q)
    assert run.meta.sample_rate_hz == pytest.approx(250.0)


def test_csv_errors_name_the_column(tmp_path: Path) -> None:
    path = tmp_path / "x.csv"
    path.write_text("t_ns,q_FR_hip\n1,0.5\n")
    with pytest.raises(MissingField, match=r"CSV has no Run joint columns .* it has \['t_ns', 'q_FR_hip'\]"):
        import_log(path, get_preset("ros2-standard"))
    (tmp_path / "map.toml").write_text(ROSTOPIC_MAP)
    with pytest.raises(MissingField, match=r"CSV has no column '%time'; it has \['t_ns', 'q_FR_hip'\]"):
        import_log(path, load_topic_map(tmp_path / "map.toml"))
    good = ",".join(f"q_{j}" for j in JOINT_NAMES)
    path.write_text(f"t_ns,{good}\n1,{','.join(['0.1'] * 12)}\n2,{','.join(['abc'] + ['0.1'] * 11)}\n")
    with pytest.raises(CorruptLog, match=r"column 'q_FR_hip': value 'abc' at data row 2 is not a number"):
        import_log(path, get_preset("ros2-standard"))


def test_topic_map_validation_names_key_and_value(tmp_path: Path) -> None:
    bad = tmp_path / "bad.toml"
    bad.write_text('clock = "j"\n[topics.j]\ntopic = "/js"\nq = "position"\ninterp = "cubic"\n')
    with pytest.raises(ConfigError, match=r"topics.j.interp.q = 'cubic'; use one of"):
        load_topic_map(bad)
    bad.write_text('clock = "j"\n[topics.j]\ntopic = "/js"\nqq = "position"\n')
    with pytest.raises(ConfigError, match=r"'qq' is neither a column group nor a topic key"):
        load_topic_map(bad)
    bad.write_text('clock = "j"\n[topics.j\n')
    with pytest.raises(ConfigError, match=r"bad.toml: topic map is not valid TOML"):
        load_topic_map(bad)
    with pytest.raises(ConfigError, match=r"unknown preset 'ros3'; known: ros2-standard, unitree-sdk"):
        get_preset("ros3")
