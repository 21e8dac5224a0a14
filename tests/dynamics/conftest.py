"""Fixtures of the dynamics tests: the Go1 model and random whole-body states."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pytest

from rina_logs.orientation import normalize_quaternions, rotation_matrices
from rina_logs.robots.model import RobotModel, load_robot


@pytest.fixture(scope="session")
def robot() -> RobotModel:
    return load_robot()


@dataclass
class States:
    quat: np.ndarray
    rot: np.ndarray
    q: np.ndarray
    dq: np.ndarray
    ddq: np.ndarray
    linvel: np.ndarray
    angvel: np.ndarray
    linacc: np.ndarray
    angacc: np.ndarray
    contact: np.ndarray
    tau_cmd: np.ndarray


@pytest.fixture(scope="session")
def states() -> States:
    """Return 120 random states around the standing pose with random stance sets."""
    rng = np.random.default_rng(7)
    n = 120
    quat = normalize_quaternions(rng.normal(size=(n, 4)))
    q = np.tile([0.0, 0.8, -1.6], 4) + rng.normal(0, 0.3, (n, 12))
    return States(
        quat=quat, rot=rotation_matrices(quat), q=q, dq=rng.normal(0, 2, (n, 12)), ddq=rng.normal(0, 20, (n, 12)),
        linvel=rng.normal(0, 1, (n, 3)), angvel=rng.normal(0, 1, (n, 3)), linacc=rng.normal(0, 3, (n, 3)),
        angacc=rng.normal(0, 3, (n, 3)), contact=rng.random((n, 4)) > 0.4, tau_cmd=rng.normal(0, 5, (n, 12)),
    )  # fmt: skip
