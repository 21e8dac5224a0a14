"""Stance reaction forces from a single-rigid-body QP over linearised friction cones (quadprog).

quadprog (Goldfarb-Idnani dual active set, dense) is used because the problem is tiny (at most 12 variables,
24 inequalities) and solved 500 times a second: it needs no sparse set-up or warm-start state and solves such a
problem in tens of microseconds, where OSQP's sparse factorisation and Python wrapper cost more per call.
"""

from __future__ import annotations

import functools

import numpy as np
import numpy.typing as npt

from rina_logs._optional import requires_extra

with requires_extra("twin"):
    import quadprog

Mat = npt.NDArray[np.float64]


@functools.lru_cache(maxsize=32)
def friction_constraints(n: int, mu: float, fz_min: float, fz_max: float) -> tuple[Mat, Mat]:
    """Return (C, d) with C @ f >= d encoding a 4-face friction pyramid and fz bounds for ``n`` feet.

    ``f`` stacks the feet's world (x, y, z) reaction forces. C has shape (6n, 3n). Cached: do not modify.
    """
    block = np.array([
        [-1.0, 0.0, mu], [1.0, 0.0, mu], [0.0, -1.0, mu], [0.0, 1.0, mu], [0.0, 0.0, 1.0], [0.0, 0.0, -1.0],
    ])  # fmt: skip
    c = np.zeros((6 * n, 3 * n))
    d = np.zeros(6 * n)
    for i in range(n):
        c[6 * i : 6 * i + 6, 3 * i : 3 * i + 3] = block
        d[6 * i + 4] = fz_min
        d[6 * i + 5] = -fz_max
    return c, d


def solve_dense_qp(h: Mat, g: Mat, c: Mat, d: Mat) -> Mat | None:
    """Return argmin ½xᵀHx + gᵀx subject to C x >= d, or None when quadprog reports it infeasible."""
    try:
        return np.asarray(quadprog.solve_qp(h, -g, c.T, d, 0)[0])
    except ValueError as err:
        if "inconsistent" not in str(err):  # quadprog's infeasibility message; anything else is a bug
            raise
        return None


def solve_dense_qp_t(h: Mat, g: Mat, c_t: Mat, d: Mat) -> Mat | None:
    """Return :func:`solve_dense_qp`'s answer for constraints given transposed (``c_t`` = Cᵀ, quadprog's layout)."""
    try:
        return np.asarray(quadprog.solve_qp(h, -g, c_t, d, 0)[0])
    except ValueError as err:
        if "inconsistent" not in str(err):
            raise
        return None


@functools.lru_cache(maxsize=8)
def _wrench_map_template(n: int) -> Mat:
    """Return the (6, 3n) force-to-wrench map with the force rows filled and the moment rows zero (cached)."""
    a = np.zeros((6, 3 * n))
    a[:3] = np.tile(np.eye(3), n)
    return a


def srb_forces(
    feet: Mat,
    com: Mat,
    mass: float,
    inertia_world: Mat,
    acc_lin: Mat,
    acc_ang: Mat,
    gravity: float,
    mu: float,
    fz_min: float,
    fz_max: float,
    weights: Mat,
    regularisation: float,
) -> Mat:
    """Return the stance reaction forces (n, 3), world frame, that best produce the desired base wrench.

    Single rigid body about the CoM: sum f = m (a + g), sum (p_i - c) x f = I w_dot. Minimises the weighted
    wrench error plus ``regularisation`` * |f|² inside the friction pyramid. ``feet`` (n, 3) are stance feet.
    """
    n = feet.shape[0]
    a = _wrench_map_template(n).copy()
    r = feet - com
    rx, ry, rz = r[:, 0], r[:, 1], r[:, 2]
    a[3, 1::3], a[3, 2::3] = -rz, ry  # rows 3..5: the moment (p_i - c) x f_i, i.e. skew(p_i - c) @ f_i
    a[4, 0::3], a[4, 2::3] = rz, -rx
    a[5, 0::3], a[5, 1::3] = -ry, rx
    b = np.empty(6)
    b[:3] = mass * acc_lin
    b[2] += mass * gravity
    b[3:] = inertia_world @ acc_ang
    aw = a.T * weights
    hess = aw @ a
    hess.flat[:: 3 * n + 1] += regularisation
    grad = -aw @ b
    c, d = friction_constraints(n, mu, fz_min, fz_max)
    f = solve_dense_qp(hess, grad, c, d)
    if f is None:  # cannot happen with fz_min <= fz_max, kept as a safe fallback: equal vertical support
        f = np.zeros(3 * n)
        f[2::3] = mass * gravity / n
    return f.reshape(n, 3)
