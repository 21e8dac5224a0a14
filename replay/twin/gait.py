"""Trot gait scheduler: which legs are in stance and how far through their stance or swing they are."""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
import numpy.typing as npt

# Leg order FR, FL, RR, RL; a trot pairs the diagonals FR+RL and FL+RR half a period apart.
TROT_OFFSETS: tuple[float, float, float, float] = (0.0, 0.5, 0.5, 0.0)


class GaitState(NamedTuple):
    """Per-leg schedule at one instant (arrays of shape (4,), leg order FR, FL, RR, RL)."""

    stance: npt.NDArray[np.bool_]  # leg scheduled in stance
    progress: npt.NDArray[np.float64]  # 0..1 through the current stance or swing segment
    remaining: npt.NDArray[np.float64]  # seconds left in the current segment


class TrotScheduler:
    """Periodic trot: each leg is in stance for ``duty`` of ``period``, diagonals half a period apart."""

    def __init__(self, period: float, duty: float, offsets: tuple[float, ...] = TROT_OFFSETS) -> None:
        self.period = float(period)
        self.duty = float(duty)
        self.offsets = tuple(float(o) for o in offsets)
        self.stance_time = self.duty * self.period
        self.swing_time = (1.0 - self.duty) * self.period
        self._standing = GaitState(
            np.ones(len(offsets), dtype=bool), np.zeros(len(offsets)), np.full(len(offsets), self.stance_time)
        )

    def state(self, t_gait: float) -> GaitState:
        """Return the schedule at ``t_gait`` seconds after the gait started (before 0: all legs in stance)."""
        if t_gait < 0.0:
            return self._standing
        cycles = t_gait / self.period
        stance, progress, remaining = [], [], []
        for offset in self.offsets:  # four legs: plain floats beat numpy's per-call overhead here
            phase = (cycles + offset) % 1.0
            if phase < self.duty:
                s = phase / self.duty
                stance.append(True)
                remaining.append((1.0 - s) * self.stance_time)
            else:
                s = (phase - self.duty) / (1.0 - self.duty)
                stance.append(False)
                remaining.append((1.0 - s) * self.swing_time)
            progress.append(s)
        return GaitState(np.array(stance), np.array(progress), np.array(remaining))
