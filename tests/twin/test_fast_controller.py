"""The compiled path of the twin's controller and joint drive computes what the plain numpy reference computes.

The default ``WBICController`` runs its task list, task priorities, relaxation QP set-up and MPC condensing in
compiled kernels (benchmarks/twin_command_speed.py); ``WBICController(reference=True)`` runs the original numpy
code. Their sums run in another order, so they agree to rounding, not bit for bit: every output of every step and
every column of a closed-loop log must agree to 1e-9 of the column's scale.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from rina_logs.replay.twin.controller import ControllerObs, ControlOutput, WBICController
from rina_logs.replay.twin.preset_models import JointDrive
from rina_logs.replay.twin.presets import controller_config, get_preset
from rina_logs.replay.twin.scenarios import get_scenario
from rina_logs.replay.twin.sim import simulate
from rina_logs.replay.twin.wbic import (
    Task,
    fast_prioritised_accelerations,
    fast_relax_and_solve,
    prioritised_accelerations,
    relax_and_solve,
)

TOL = 1e-9


def _rel(a: np.ndarray, b: np.ndarray) -> float:
    """Return max |a - b| over the larger of max |a| and 1."""
    return float(np.abs(np.asarray(a, float) - np.asarray(b, float)).max() / max(1.0, float(np.abs(a).max())))


class _Both:
    """Runs the compiled and the reference controller side by side on the same observations; the loop gets the first."""

    dt = 0.002

    def __init__(self, preset: str) -> None:
        self.fast = WBICController(config=controller_config(preset))
        self.ref = WBICController(config=controller_config(preset), reference=True)
        self.worst: dict[str, float] = dict.fromkeys(("tau", "foot_forces", "q_des", "dq_des"), 0.0)
        self.steps = 0
        self.swing_steps = 0

    def reset(self, obs: ControllerObs) -> None:
        self.fast.reset(obs)
        self.ref.reset(obs)

    def step(self, obs: ControllerObs, b_ex: np.ndarray) -> ControlOutput:
        out, ref = self.fast.step(obs, b_ex), self.ref.step(obs, b_ex)
        np.testing.assert_array_equal(out.contact_plan, ref.contact_plan)
        for name in self.worst:
            self.worst[name] = max(self.worst[name], _rel(getattr(ref, name), getattr(out, name)))
        self.steps += 1
        self.swing_steps += int(not out.contact_plan.all())
        return out


@pytest.mark.parametrize("preset", ["go1", "legacy"])
def test_every_step_matches_the_reference_on_the_same_observations(preset: str) -> None:
    both = _Both(preset)
    scenario = get_scenario("mount").with_overrides(twin=preset, payload="7.5lb-FL")
    log = simulate(scenario, duration=1.5, controller=both)
    assert not log.fell and both.steps == 750
    assert both.swing_steps > 200  # the gait ran: swing-foot tasks, not only the standing settle
    if preset == "go1":
        assert both.fast.mpc is not None and both.fast.mpc.solves > 20 and both.ref.mpc is not None
        assert both.fast.mpc.solves == both.ref.mpc.solves
    assert max(both.worst.values()) > 0.0  # the two paths sum in other orders: this compares two computations
    assert max(both.worst.values()) < TOL, both.worst


@pytest.mark.parametrize("preset", ["go1", "legacy"])  # legacy holds an integrated xy position target, go1 does not
def test_base_accelerations_are_the_numpy_form_bit_for_bit(preset: str) -> None:
    # the scalar base PD law must be the elementwise numpy form exactly (same operations, same order), not to rounding
    both = _Both(preset)
    seen: dict[str, list[tuple[np.ndarray, ...]]] = {"fast": [], "ref": []}
    for name, ctl in (("fast", both.fast), ("ref", both.ref)):
        inner = ctl._base_accelerations

        def recorded(*args: object, _inner: object = inner, _name: str = name) -> tuple[np.ndarray, ...]:
            out = _inner(*args)  # type: ignore[operator]
            seen[_name].append((*out, np.asarray(both.fast.p_des if _name == "fast" else both.ref.p_des)))
            return out  # type: ignore[no-any-return]

        ctl._base_accelerations = recorded  # type: ignore[method-assign]
    scenario = get_scenario("mount").with_overrides(twin=preset, payload="7.5lb-FL")
    log = simulate(scenario, duration=1.0, controller=both)
    assert not log.fell and len(seen["fast"]) == len(seen["ref"]) == 500
    moved = 0
    for fast, ref in zip(seen["fast"], seen["ref"], strict=True):
        for a, b in zip(fast, ref, strict=True):
            np.testing.assert_array_equal(a, b)
        moved += int(np.abs(fast[0][:2]).max() > 1e-3)
    assert moved > 100  # the base was driven (horizontal accelerations), not only held


def test_closed_loop_log_matches_the_reference_controller() -> None:
    scenario = get_scenario("mount").with_overrides(twin="go1", payload="7.5lb-FL")
    fast = simulate(scenario, duration=1.2)
    ref = simulate(scenario, duration=1.2, controller=WBICController(config=controller_config("go1"), reference=True))
    compared = 0
    for f in dataclasses.fields(fast):
        a = getattr(fast, f.name)
        if isinstance(a, np.ndarray) and a.size:
            assert _rel(getattr(ref, f.name), a) < TOL, f.name
            compared += 1
    assert compared >= 15


def test_prioritised_kernel_matches_numpy_and_falls_back_when_not_definite() -> None:
    rng = np.random.default_rng(3)
    nv = 18
    root = rng.normal(size=(nv, nv))
    m_inv = np.linalg.inv(root @ root.T + nv * np.eye(nv))
    jc = rng.normal(size=(6, nv))
    tasks = [Task(rng.normal(size=(k, nv)), rng.normal(size=k), rng.normal(size=k)) for k in (3, 3, 6)]
    ref = prioritised_accelerations(m_inv, jc, np.ones(6), tasks)
    fast = fast_prioritised_accelerations(m_inv, jc, np.ones(6), tasks)
    assert _rel(ref, fast) < TOL and np.abs(ref).max() > 0.1
    # a task with no rows' worth of Jacobian (e.g. a foot whose joints are locked): without damping its matrix is
    # zero, the compiled Cholesky reports it, and the numpy reference (least squares) answers instead
    clash = [tasks[0], Task(np.zeros((3, nv)), np.zeros(3), np.ones(3))]
    ref = prioritised_accelerations(m_inv, jc, np.ones(6), clash, damping=0.0)
    fast = fast_prioritised_accelerations(m_inv, jc, np.ones(6), clash, damping=0.0)
    assert np.isfinite(ref).all()
    np.testing.assert_array_equal(fast, ref)


def test_relax_kernel_matches_numpy_with_torque_limits_active() -> None:
    rng = np.random.default_rng(5)
    nv = 18
    root = rng.normal(size=(nv, nv))
    mass = root @ root.T + nv * np.eye(nv)
    jc = rng.normal(size=(6, nv))
    args = (mass, rng.normal(size=nv) * 10, jc, rng.normal(size=nv), np.tile([0.0, 0.0, 60.0], 2), 0.6, 2.0, 200.0)
    for tau_max in (np.full(12, 1e3), np.full(12, 5.0)):  # loose, then limits that bind
        ref = relax_and_solve(*args, tau_max, np.full(6, 10.0), 1e-3)
        fast = fast_relax_and_solve(*args, tau_max, np.full(6, 10.0), 1e-3)
        for name in ("tau", "forces", "vdot", "delta"):
            assert _rel(getattr(ref, name), getattr(fast, name)) < TOL, name
    assert np.abs(fast.tau).max() == pytest.approx(5.0)


def test_joint_drive_kernel_is_the_numpy_envelope_bit_for_bit() -> None:
    preset = get_preset("go1")
    tau_max = np.tile([23.7, 23.7, 35.55], 4)
    drive = JointDrive(preset, tau_max)
    rng = np.random.default_rng(11)
    w_max = np.tile(np.asarray(preset.no_load_speed, float), 4)
    for _ in range(200):
        tau_ff, q, q_des = rng.normal(0, 30, 12), rng.normal(size=12), rng.normal(size=12)
        dq, dq_des = rng.normal(0, 20, 12), rng.normal(0, 20, 12)
        tau = tau_ff.copy()
        tau += drive.kp * (q_des - q) + drive.kd * (dq_des - dq)
        frac = np.minimum(np.maximum((1.0 - np.abs(dq) / w_max) * (1.0 / (1.0 - drive.knee)), 0.0), 1.0)
        limit = np.where(tau * dq > 0, tau_max * frac, tau_max)
        expected = np.minimum(np.maximum(tau, -limit), limit)
        np.testing.assert_array_equal(drive.torque(tau_ff, q, dq, q_des, dq_des), expected)
    limit = np.where(tau_ff * dq > 0, tau_max * frac, tau_max)  # no targets: feed-forward only, then the envelope
    np.testing.assert_array_equal(drive.torque(tau_ff, q, dq, None, None), np.clip(tau_ff, -limit, limit))
