"""Issue 7 §5 through the field path: the twin logs of test_twin_acceptance, estimated first (est_* and contact_*
from ``estimate_run``, not the twin's ground truth), then diagnosed. Same bounds: named, within 15 %, cut >= 50 %,
and "no significant effect" on the clean log.
"""

from __future__ import annotations

import copy
from collections.abc import Callable

import numpy as np
import pytest

from rina_logs.diagnose.motion import motion_from_run
from rina_logs.diagnose.pipeline import DiagnoseConfig, RunDiagnosis, diagnose_run
from rina_logs.estimation.pipeline import estimate_run
from rina_logs.robots.model import RobotModel
from rina_logs.run import Run
from tests.fixtures.diagnose_cases import CASES

Maker = Callable[[str], tuple[Run, RunDiagnosis]]


def joint_rmse(rd: RunDiagnosis, after: bool) -> float:
    return float(np.sqrt(np.mean(rd.rmse(after)[rd.robot.v_index] ** 2)))


@pytest.fixture(scope="module")
def estimated(diagnose_twin: Maker, robot: RobotModel) -> Callable[[str], tuple[Run, RunDiagnosis]]:
    cache: dict[str, tuple[Run, RunDiagnosis]] = {}

    def make(name: str) -> tuple[Run, RunDiagnosis]:
        if name not in cache:
            run = estimate_run(diagnose_twin(name)[0], robot)
            cache[name] = (run, diagnose_run(run, robot, DiagnoseConfig()))
        return cache[name]

    return make


# make test keeps the demo's effect (friction on one leg) through estimate; the other cases, each a twin log
# estimated and diagnosed (~10 s apiece), are the acceptance tier (test_twin_acceptance.py finds all of them fast
# from the twin's ground-truth state)
LATER = pytest.mark.acceptance


@pytest.mark.parametrize(
    "case", [pytest.param("payload", marks=LATER), "friction_FR", pytest.param("motor_RL_thigh", marks=LATER),
             pytest.param("delay_4ms", marks=LATER)],
)  # fmt: skip
def test_effect_found_through_estimate(estimated: Maker, case: str) -> None:
    _, rd = estimated(case)
    assert rd.motion.sources["base_linvel"] == "est_linvel" and rd.motion.sources["contact"] == "contact"
    truth = CASES[case].truth
    found = {f.label: f.params for f in rd.diagnosis.found}
    assert set(found) == set(truth), list(found)
    for label, params in truth.items():
        for key, value in params.items():
            assert abs(found[label][key] - value) <= 0.15 * abs(value), (label, key, found[label][key], value)
    before, after = joint_rmse(rd, False), joint_rmse(rd, True)
    assert after <= 0.5 * before, f"{case}: held-out joint RMSE {before:.4f} -> {after:.4f}"


@LATER
def test_clean_through_estimate(estimated: Maker) -> None:
    _, rd = estimated("clean")
    assert rd.diagnosis.found == []
    assert joint_rmse(rd, False) < 0.03  # the estimation floor the effects above are judged against


def test_estimates_derivatives_are_taken_again_with_one_window(estimated: Maker) -> None:
    """estimate's ddq and base accelerations use its own wider windows: the diagnosis differentiates them alike."""
    run, rd = estimated("friction_FR")  # any estimated log: the one make test has already diagnosed
    assert rd.motion.sources["ddq"].startswith("d/dt dq")
    assert rd.motion.sources["base_linacc"] == "d/dt est_linvel"
    # a log that carries ddq itself (no estimate stage says it differentiated them) keeps it
    meta = copy.deepcopy(run.meta)
    meta.stages = [s for s in meta.stages if s.name != "estimate"]
    assert motion_from_run(Run(table=run.table, meta=meta)).sources["ddq"] == "ddq"
