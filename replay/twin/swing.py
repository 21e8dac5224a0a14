"""Swing-foot reference: smooth horizontal transfer and a two-piece vertical lift, with analytic derivatives."""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

Vec = npt.NDArray[np.float64]


def _smoothstep(s: float) -> tuple[float, float, float]:
    """Return the cubic Bezier blend 3s²-2s³ and its first two derivatives with respect to s."""
    return s * s * (3.0 - 2.0 * s), 6.0 * s * (1.0 - s), 6.0 - 12.0 * s


def swing_reference(
    p0: Vec, pf: Vec, height: float, s: float, duration: float, xy_end: float = 1.0
) -> tuple[Vec, Vec, Vec]:
    """Return (position, velocity, acceleration) of the swing foot at progress ``s`` in [0, 1].

    Horizontal motion blends lift-off ``p0`` to touchdown ``pf`` with a cubic Bezier (zero velocity at both
    ends) over the first ``xy_end`` of the swing, so the foot comes down vertically and does not stub its toe
    on uneven ground; vertical motion rises by ``height`` over the first half and comes down onto ``pf[2]``
    over the second, each half a cubic Bezier, so the foot lands with zero vertical velocity.
    """
    s = min(max(s, 0.0), 1.0)
    t_xy = xy_end * duration
    b, db, ddb = _smoothstep(min(s / xy_end, 1.0))
    d = pf - p0
    pos = p0 + d * b
    vel = d * (db / t_xy)
    acc = d * (ddb / t_xy**2)
    apex = max(p0[2], pf[2]) + height
    if s < 0.5:
        bz, dbz, ddbz = _smoothstep(2.0 * s)
        z0, z1 = p0[2], apex
    else:
        bz, dbz, ddbz = _smoothstep(2.0 * s - 1.0)
        z0, z1 = apex, pf[2]
    pos[2] = z0 + (z1 - z0) * bz
    vel[2] = (z1 - z0) * dbz * 2.0 / duration
    acc[2] = (z1 - z0) * ddbz * 4.0 / duration**2
    return pos, vel, acc
