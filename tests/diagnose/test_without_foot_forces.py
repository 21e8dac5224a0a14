"""Issue 15: a log with no foot-force channel and an undeclared payload — no phantom link masses.

The estimator infers contacts from the torques there; the diagnosis widens those inferred stances (a swing foot
taken as in stance only costs information, a stance foot taken as in swing reads as phantom link masses).
"""

from __future__ import annotations

from pathlib import Path

import pytest

from rina_logs.diagnose.kinematic import observability_warnings
from rina_logs.diagnose.pipeline import DiagnoseConfig, diagnose_run
from rina_logs.errors import ConfigError
from rina_logs.estimation.pipeline import estimate_run
from rina_logs.robots.model import RobotModel
from rina_logs.run import Run
from tests.fixtures.diagnose_cases import payload_plant, twin_run

MASS, COM = 1.5, (0.03, 0.0, 0.08)


def test_payload_without_foot_forces_is_found_and_no_link_mass(tmp_path: Path, robot: RobotModel) -> None:
    run = twin_run(tmp_path, "payload_noff", plant=payload_plant(tmp_path, MASS, COM))
    bare = Run(table=run.table.drop(columns=[c for c in run.table.columns if c.startswith("foot_force")]),
               meta=run.meta, path=run.path)  # fmt: skip
    est = estimate_run(bare, robot)
    stage = est.meta.stage("estimate")
    assert stage is not None and stage.params["contact_source"] == "torque"
    rd = diagnose_run(est, robot, DiagnoseConfig())
    found = {f.candidate.effect: f.params for f in rd.diagnosis.found}
    print({f.label: f.params for f in rd.diagnosis.found})
    assert "inferred: stance widened" in rd.motion.sources["contact"]
    assert "link_mass" not in found and set(found) == {"payload"}
    # stated tolerance: mass within 5 %, centre of mass within 1 cm
    assert found["payload"]["mass"] == pytest.approx(MASS, rel=0.05)
    for axis, value in zip(("com_x", "com_y", "com_z"), COM, strict=True):
        assert found["payload"][axis] == pytest.approx(value, abs=0.01)
    (warning,) = observability_warnings(est)
    assert "contacts not measured" in warning and "torque" in warning
    # contacts from newton foot sensors are used as they are
    assert "widened" not in diagnose_run(estimate_run(run, robot), robot).motion.sources["contact"]


def test_contact_margin_is_validated() -> None:
    with pytest.raises(ConfigError, match=r"uncertain_contact_margin_s=0\.5 must be in \[0, 0\.2\] s"):
        DiagnoseConfig(uncertain_contact_margin_s=0.5)
