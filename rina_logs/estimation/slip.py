"""Which stance feet to believe: the filter's own weight of a foot, and slipping feet found against the IMU.

Two things make a stance foot's implied base velocity wrong on a real floor, and both must be kept out of the
leg-odometry calibration (:mod:`.calibration`) as the filter keeps them out of its velocity updates:

- **Touchdown.** A foot that has just touched down is still moving (it slides on impact, more so on a low-friction
  floor). The filter gives it a measurement variance ``σ² (1 + (1 − trust)(S − 1))`` while its trust ramps up, so
  in effect it ignores the ramp. A fit that weighted those samples linearly by ``trust`` would see a leg odometry
  that under-reads every velocity change and learn a scale the filter's own inputs do not have (the spurious 1.02
  of the μ = 0.35 twin floor). :func:`filter_weights` gives the fit the filter's weights.
- **Slip in stance.** A planted foot that slides implies a base velocity that neither the other stance feet nor
  the IMU support. :func:`slipping` compares each stance foot with a reference that is the IMU's integrated
  specific force within about a stride, anchored to the gait-averaged consensus of the stance feet over longer
  times (a zero-phase complementary filter: the IMU says how the velocity changes inside the stride, the legs
  where it is on average). A leg-odometry scale error moves the consensus with it, so the test does not read a
  scale as slip. A foot is slipping where it departs from the reference by more than ``k`` robust standard
  deviations of its own stance residual (at least ``min_gate``); the reference is then rebuilt without the
  slipping feet and the test repeated once.
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

FloatArray = npt.NDArray[np.float64]
BoolArray = npt.NDArray[np.bool_]

#: a foot departing from the IMU/consensus reference by more than SLIP_K robust standard deviations of its own
#: stance residual, and at least SLIP_MIN_GATE m/s horizontally, is slipping
SLIP_K = 6.0
SLIP_MIN_GATE = 0.08
#: the legs anchor the reference over this time; inside it the IMU's velocity changes hold
REFERENCE_S = 0.5


def filter_weights(trust: FloatArray, swing_scale: float) -> FloatArray:
    """Return the relative information (N, 4) in [0, 1] the filter gives each foot's velocity.

    That is ``1 / (1 + (1 − trust)(S − 1))`` with ``S`` the swing variance multiplier: 1 in stance, ~0 in the ramp.
    """
    return np.asarray(1.0 / (1.0 + (1.0 - trust) * (swing_scale - 1.0)), dtype=np.float64)


def _centred_mean(a: FloatArray, weight: FloatArray, width: int) -> FloatArray:
    """Return the centred ``width``-sample moving mean of ``a`` (N, k) weighted by ``weight`` (N,); NaN where empty."""
    pad = width // 2
    n = a.shape[0]
    csum = np.cumsum(np.vstack([np.zeros((1, a.shape[1])), a * weight[:, None]]), axis=0)
    wsum = np.cumsum(np.concatenate([[0.0], weight]))
    lo, hi = np.clip(np.arange(n) - pad, 0, n), np.clip(np.arange(n) + pad + 1, 0, n)
    den = wsum[hi] - wsum[lo]
    out = (csum[hi] - csum[lo]) / np.where(den > 1e-9, den, np.nan)[:, None]
    return np.asarray(out, dtype=np.float64)


def reference_velocity(foot_vel: FloatArray, weight: FloatArray, acc_world: FloatArray, dt: float,
                       width_s: float = REFERENCE_S) -> FloatArray:  # fmt: skip
    """Return the base velocity (N, 3) the IMU gives within ``width_s`` and the weighted stance feet give on average."""
    wsum = weight.sum(axis=1)
    v_leg = np.einsum("nl,nla->na", weight, foot_vel) / np.where(wsum > 0, wsum, 1.0)[:, None]
    v_imu = np.cumsum(acc_world, axis=0) * dt  # velocity up to an unknown constant (and a slow bias drift)
    have = (wsum > 0.5).astype(np.float64)
    offset = _centred_mean(v_leg - v_imu, have, max(3, round(width_s / dt)))
    # where no foot is trusted for a whole window, carry the nearest known offset
    idx = np.where(np.isfinite(offset[:, 0]), np.arange(len(offset)), -1)
    idx = np.maximum.accumulate(idx)
    first = int(np.argmax(idx >= 0)) if np.any(idx >= 0) else 0
    idx = np.where(idx >= 0, idx, first)
    offset = np.nan_to_num(offset[idx])
    return np.asarray(v_imu + offset, dtype=np.float64)


def slipping(foot_vel: FloatArray, weight: FloatArray, acc_world: FloatArray, dt: float, *, k: float = SLIP_K,
             min_gate: float = SLIP_MIN_GATE) -> tuple[BoolArray, FloatArray]:  # fmt: skip
    """Return where a weighted stance foot slips (N, 4) and each leg's gate (4,), m/s (horizontal departure).

    ``foot_vel`` (N, 4, 3) world-frame base velocity each foot implies, ``weight`` (N, 4) the filter's weights
    (:func:`filter_weights`), ``acc_world`` (N, 3) gravity-compensated specific force.
    """
    stance = weight > 0.5
    slip = np.zeros_like(stance)
    gate = np.full(4, min_gate)
    for _ in range(2):
        ref = reference_velocity(foot_vel, np.where(slip, 0.0, weight), acc_world, dt)
        dev = np.linalg.norm(foot_vel[:, :, :2] - ref[:, None, :2], axis=2)  # (N, 4)
        for leg in range(4):
            d = dev[stance[:, leg] & ~slip[:, leg], leg]
            if d.size >= 16:
                # the deviation's norm is Rayleigh-like: its median is ~1.18 σ of one axis
                gate[leg] = max(min_gate, k * float(np.median(d)) / 1.18)
        slip = stance & (dev > gate[None, :])
    return slip, gate
