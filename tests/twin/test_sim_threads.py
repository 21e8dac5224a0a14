"""A twin run is bit-reproducible whatever BLAS thread count its caller runs with (a notebook, a worker)."""

from __future__ import annotations

import numpy as np
from threadpoolctl import threadpool_info, threadpool_limits

from rina_logs.replay.twin.scenarios import get_scenario
from rina_logs.replay.twin.sim import simulate


class ThreadProbe:
    """No compensation; records the largest BLAS/OpenMP pool size seen inside the control loop."""

    name = "probe"

    def __init__(self) -> None:
        self.most_threads = 0

    def reset(self) -> None:
        """Nothing to forget."""

    def update(self, obs: object, a_ex: np.ndarray, y_prev: np.ndarray | None) -> np.ndarray:
        """Return zeros after noting the pools' sizes."""
        self.most_threads = max([self.most_threads, *(p["num_threads"] for p in threadpool_info())])
        return np.zeros_like(a_ex)


def test_simulate_runs_with_one_blas_thread_and_agrees_bit_for_bit() -> None:
    scenario = get_scenario("7.5lb-F").with_overrides(profile="forward")
    logs = []
    for threads in (2, 1):  # the caller's setting: a 2-thread BLAS (a notebook on this machine), then 1
        probe = ThreadProbe()
        with threadpool_limits(limits=threads):
            logs.append(simulate(scenario, duration=0.6, compensator=probe, seed=3))
            after = max(p["num_threads"] for p in threadpool_info())
        assert probe.most_threads == 1, threads  # inside the loop: one thread, whatever the caller had
        assert after == threads  # and the caller's setting is restored
    a, b = logs
    for name in ("q", "dq", "tau_meas", "tau_cmd", "a_ex", "gt_pos", "gt_linvel", "gt_angvel", "est_linvel"):
        assert np.array_equal(getattr(a, name), getattr(b, name)), name
