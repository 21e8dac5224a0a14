"""sample_logs/ is current: files match the manifest and the generator, and a fresh re-run reproduces them."""

from __future__ import annotations

import json
from pathlib import Path
from types import ModuleType

import numpy as np
import pytest

from rina_logs.effect_names import canonical
from rina_logs.files import sha256_file
from rina_logs.importers.pipeline import import_log
from rina_logs.importers.presets import get_preset
from tests.fixtures.scripts import load_script

ROOT = Path(__file__).resolve().parents[2]


def _generator() -> ModuleType:
    return load_script("scripts/make_sample_logs.py")


@pytest.fixture(scope="module")
def gen() -> ModuleType:
    return _generator()


def test_manifest_matches_the_generator_and_the_files(gen: ModuleType) -> None:
    manifest = json.loads((gen.SAMPLE_DIR / "MANIFEST.json").read_text())
    entries = {e["file"]: e for e in manifest["samples"]}
    assert set(entries) == {s.file for s in gen.SAMPLES}, "run scripts/make_sample_logs.py"
    assert {Path(f).suffix for f in entries} == {".mcap", ".db3", ".bag", ".csv", ".lcm"}
    for s in gen.SAMPLES:
        entry = entries[s.file]
        assert {k: entry[k] for k in s.spec()} == s.spec(), f"{s.file}: generator inputs changed; regenerate"
        path = gen.SAMPLE_DIR / s.file
        assert path.stat().st_size <= 2_000_000
        assert sha256_file(path) == entry["sha256"], f"{s.file} differs from the manifest"
        assert not entry["fell"]


# the bare MCAP, the CSV with an undeclared effect and the go1 twin's LCM log
@pytest.mark.parametrize("index", [0, 3, 5])
def test_a_fresh_run_reproduces_the_committed_log(gen: ModuleType, index: int) -> None:
    sample = gen.SAMPLES[index]
    diffs = gen.compare_prefix(sample, gen.SAMPLE_DIR, seconds=1.0)
    assert max(diffs.values()) < 1e-6, f"{sample.file} is stale ({diffs}); run scripts/make_sample_logs.py"


def test_undeclared_effect_is_ground_truth_only(gen: ModuleType) -> None:
    run = import_log(gen.SAMPLE_DIR / "mount_undeclared_friction.csv", get_preset("ros2-standard"))
    assert run.meta.payload.label == "mount"
    friction = [e for e in run.meta.effects if e.name == "joint_friction"]  # diagnose's name, as written
    assert all(e.name == canonical(e.name) for e in run.meta.effects)
    assert friction and friction[0].params["declared"] is False and friction[0].params["coulomb"] == 0.3


def test_samples_import_at_their_rate_and_length(gen: ModuleType) -> None:
    manifest = json.loads((gen.SAMPLE_DIR / "MANIFEST.json").read_text())
    rates = []
    for entry in manifest["samples"]:
        preset = "cheetah-lcm" if entry["format"] == "lcm" else "ros2-standard"
        run = import_log(gen.SAMPLE_DIR / entry["file"], get_preset(preset))
        dt = np.diff(run.t_ns) * 1e-9
        assert np.median(dt) == pytest.approx(1.0 / entry["rate_hz"], rel=1e-6), entry["file"]
        assert (run.t_ns[-1] - run.t_ns[0]) * 1e-9 >= 3.0 - 2.0 / entry["rate_hz"], entry["file"]
        rates.append(entry["rate_hz"])
    assert rates.count(500.0) >= 3  # the compressed formats carry the robot's full 500 Hz


def test_lcm_sample_is_a_go1_cheetah_log_the_demo_leaves_out(gen: ModuleType, tmp_path: Path) -> None:
    """The LCM sample carries the Cheetah-software channels and the go1 twin's payload, outside the demo's set."""
    from rina_logs._api import collect_logs

    samples = json.loads((gen.SAMPLE_DIR / "MANIFEST.json").read_text())["samples"]
    (entry,) = [e for e in samples if e["format"] == "lcm"]
    path = gen.SAMPLE_DIR / entry["file"]
    run = import_log(path, get_preset("cheetah-lcm"))
    assert run.meta.payload.label == "7.5lb-FL" and run.meta.payload.declared
    assert entry["twin"] == "go1" and not entry["fell"]
    # float32 in the Cheetah types: the commanded torque is the log's tau_ff, non-zero on every joint
    assert np.all(np.abs(run.array("tau_cmd")).max(axis=0) > 0.5)
    logs, errors = collect_logs([gen.SAMPLE_DIR])
    assert not errors and path not in logs  # `rina-logs demo` imports sample_logs/ without its subfolders
