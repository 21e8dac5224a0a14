"""Fixtures for the twin harness tests: a standing PD controller (independent of the WBIC controller)."""

from __future__ import annotations

import numpy as np
import pytest

from rina_logs.replay.twin.controller import ControllerObs, ControlOutput


class StandingPD:
    """Holds the joints at their pose at reset with a stiff PD; all four legs planned in stance."""

    dt = 0.002

    def __init__(self, kp: float = 60.0, kd: float = 2.0, gain: float = 1.0) -> None:
        self.kp, self.kd, self.gain = kp, kd, gain
        self.q0 = np.zeros(12)

    def reset(self, obs: ControllerObs) -> None:
        self.q0 = np.asarray(obs.q, dtype=float).copy()

    def step(self, obs: ControllerObs, b_ex: np.ndarray) -> ControlOutput:
        tau = self.gain * (self.kp * (self.q0 - obs.q) - self.kd * obs.dq)
        return ControlOutput(tau=tau, contact_plan=np.ones(4, dtype=bool), foot_forces=np.zeros((4, 3)))


@pytest.fixture
def standing_pd() -> StandingPD:
    return StandingPD()
