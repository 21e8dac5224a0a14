"""Algorithm 2 of the RINA paper (on-the-go adaptation of M), once, for both replays.

Notation follows the paper: at step t the basis z_t = Ψ(x_t) (1, B) and the residual
y_t = a_act_t − a_ex_t (1, J). At every step t > 0 the pair (z_{t−1}, y_{t−1}) joins the
buffer; when t mod K == 0 the mixing matrix is re-solved from the buffer,

    M* = (ZᵀZ + ρI)⁻¹ ZᵀY              (Eq. 4, ridge-regularised; W rows, W ≥ K)
    M* ← γ M*/‖M*‖_F  if ‖M*‖_F > γ     (line 8)
    M  ← β M* + (1 − β) M               (line 9; the first update takes M = M*)

and the prediction is ŷ_t = z_t M (zero until the first update). With K = 5 samples and
B = 16 basis functions ZᵀZ has rank ≤ 5, so the plain normal equations are singular:
the solve uses a ridge ρ (default) or a window of W > K samples, and with ρ = 0 and
W < B the minimum-norm least-squares solution Zᵀ(ZZᵀ)⁻¹Y. ``describe()`` says which.

The second law is the discrete Kalman-filter form of Neural-Fly's adaptation
(O'Connell et al., Science Robotics 2022, Eq. 7 in discrete time): vec(M) is the state,
y_t = z_t M + v (v ~ N(0, r I)), M drifts as M ← (1 − λ) M + w (w ~ N(0, q I)). With
isotropic noises every joint shares one B×B covariance P, so each sample costs one
rank-one update and no window is ever inverted.

This module holds the configuration, the plain step-by-step law (``OnlineAdapter``,
used by the closed loop and as the reference) and the Kalman law; the vectorised
replay over whole logs is in ``models.adaptation_batch``. It sits with the models (below replay) because
the residual evaluation scores the on-the-go methods with it too.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from rina_logs.errors import ConfigError
from rina_logs.run import JSONValue

FloatArray = npt.NDArray[np.float64]
LAWS: tuple[str, ...] = ("ls", "kalman")


@dataclass(frozen=True)
class AdaptationConfig:
    """Parameters of the adaptation law; invalid values raise ConfigError naming them."""

    law: str = "ls"
    K: int = 5  # samples per M update (update every K control steps: 100 Hz at 500 Hz)
    # Defaults chosen on an in-distribution validation log of the twin (5 lb centred, not a test condition)
    # with the trained paper-feature Ψ, whose basis vectors have norm ~400: ρ is in units of ‖z‖², so a
    # basis of another scale wants another ρ (benchmarks/replay_acceptance.py, README of the replay).
    beta: float = 0.7  # blend weight of the new solve (line 9)
    gamma: float = 10.0  # Frobenius bound of M* (line 8); public RINA code uses 10
    ridge: float = 1e3  # ρ of the M* solve
    window: int | None = None  # rows in the M* solve (None: K, as in the paper)
    kalman_q: float = 1e-5  # process noise per step, per entry of M
    kalman_r: float = 100.0  # measurement noise variance per joint (N·m)²
    kalman_p0: float = 1.0  # initial covariance of each entry of M
    kalman_forget: float = 0.0  # λ: decay of M towards 0 per step

    def __post_init__(self) -> None:
        if self.law not in LAWS:
            raise ConfigError(f"adaptation law {self.law!r} is unknown; known: {', '.join(LAWS)}")
        if isinstance(self.K, bool) or not isinstance(self.K, int) or self.K < 1:
            raise ConfigError(f"adaptation K must be an integer >= 1, got {self.K!r}")
        if not (isinstance(self.beta, int | float) and 0.0 < self.beta <= 1.0):
            raise ConfigError(f"adaptation beta must lie in (0, 1], got {self.beta!r}")
        if not (isinstance(self.gamma, int | float) and self.gamma > 0.0) or math.isnan(self.gamma):
            raise ConfigError(f"adaptation gamma must be > 0 (inf for no bound), got {self.gamma!r}")
        if not (isinstance(self.ridge, int | float) and math.isfinite(self.ridge) and self.ridge >= 0.0):
            raise ConfigError(f"adaptation ridge must be a finite number >= 0, got {self.ridge!r}")
        if self.window is not None and (
            isinstance(self.window, bool) or not isinstance(self.window, int) or self.window < self.K
        ):
            raise ConfigError(f"adaptation window must be an integer >= K = {self.K}, got {self.window!r}")
        for name in ("kalman_q", "kalman_r", "kalman_p0"):
            value = getattr(self, name)
            strict = name != "kalman_q"
            ok = isinstance(value, int | float) and math.isfinite(value) and (value > 0 if strict else value >= 0)
            if not ok:
                raise ConfigError(
                    f"adaptation {name} must be a finite number {'>' if strict else '>='} 0, got {value!r}"
                )
        if not (isinstance(self.kalman_forget, int | float) and 0.0 <= self.kalman_forget < 1.0):
            raise ConfigError(f"adaptation kalman_forget must lie in [0, 1), got {self.kalman_forget!r}")

    @property
    def W(self) -> int:
        """Return the number of samples in each M* solve."""
        return self.K if self.window is None else self.window

    def check_solvable(self, n_basis: int) -> None:
        """Raise ConfigError when a basis of ``n_basis`` functions cannot be adapted."""
        if n_basis < 1:
            raise ConfigError(f"the basis must have at least one function, got {n_basis}")

    def solve_method(self, n_basis: int) -> str:
        """Return a one-line description of how M* is solved for ``n_basis`` basis functions."""
        if self.law == "kalman":
            return (
                f"discrete Kalman filter on vec(M): q={self.kalman_q:g}, r={self.kalman_r:g}, "
                f"p0={self.kalman_p0:g}, forgetting={self.kalman_forget:g}; no window inverse"
            )
        form = f"dual form {self.W}x{self.W}" if n_basis > self.W else f"primal form {n_basis}x{n_basis}"
        if self.ridge > 0:
            return f"ridge rho={self.ridge:g} over W={self.W} samples ({form})"
        if n_basis > self.W:
            return f"minimum-norm least squares Z^T (Z Z^T)^-1 Y over W={self.W} < {n_basis} samples"
        return f"plain normal equations over W={self.W} >= {n_basis} samples"

    def describe(self, n_basis: int) -> dict[str, JSONValue]:
        """Return every parameter of the law and the solve actually used, for outputs and metadata."""
        out: dict[str, JSONValue] = {"law": self.law, "K": self.K, "update_every_steps": self.K}
        if self.law == "ls":
            out.update(beta=self.beta, gamma=_json_float(self.gamma), ridge=self.ridge, window=self.W)
        else:
            out.update(
                kalman_q=self.kalman_q, kalman_r=self.kalman_r, kalman_p0=self.kalman_p0,
                kalman_forget=self.kalman_forget,
            )  # fmt: skip
        out["solve"] = self.solve_method(n_basis)
        out["n_basis"] = n_basis
        return out


# Defaults of the adaptation law in the twin's closed loop (``compare``, the twin's rina compensators), where ŷ acts
# back on what is measured; open-loop replay and evaluate keep AdaptationConfig()'s. Chosen on 7.5 lb FL, 20 s, seed 0,
# go1 twin, models trained on 30 s per centred condition, the stance legs' ŷ fed to the controller as a trunk wrench
# (replay.twin.compensator; README, issue 16):
# - kalman_forget 0.002 (M decays to 0 over ~1 s): with 0 M winds up along basis directions the gait rarely excites
#   (the ŷ the feet cannot turn into motion is measured again as residual) and the robot fell at 1.7 s.
# - ridge 3e3: ρ is in units of ‖z‖² and this twin's trained Ψ has ‖z‖ ≈ 30. With ŷ added as torque after the
#   controller 1e3 rocked the trunk (three-axis angular +70 % against WBIC) and 1e4 was kept. Fed as a wrench, the
#   force plan puts it on the stance feet, and 1e3 gained linear 33 % at angular 7 % better (1e4: 21 % / 6 %). But
#   on grass (Table II analogue, seeds 0-2) RINA fell in 2 of 12 off-centre runs at 1e3; at 3e3 it fell in none of
#   the 36 outdoor off-centre runs (linear +25.6 %, angular +4.4 %; 1e3: +20.8 % / -32.7 %), and on grass seeds in
#   no table (3, 4) neither fell, 3e3 at the same linear error and 4 % less angular. Indoors 3e3 gives 2.5 points
#   of the linear gain away (Table I analogue: +22.9 % against +25.4 %, angular +5.9 % both).
CLOSED_LOOP_ADAPTATION = AdaptationConfig(ridge=3e3, kalman_forget=0.002)


def _json_float(x: float) -> JSONValue:
    return x if math.isfinite(x) else "inf"


def solve_mstar_one(Z: FloatArray, Y: FloatArray, ridge: float) -> FloatArray:
    """Return M* = (ZᵀZ + ρI)⁻¹ZᵀY for one window, straight from Eq. 4 (minimum norm when ρ = 0)."""
    B = Z.shape[1]
    if ridge == 0.0:
        if Z.shape[0] < B:
            gram = Z @ Z.T
            try:
                return np.asarray(Z.T @ np.linalg.solve(gram, Y), dtype=np.float64)
            except np.linalg.LinAlgError as err:
                raise ConfigError(f"M* solve singular (Z Zᵀ of rank < {Z.shape[0]}); use ridge > 0") from err
        try:
            return np.asarray(np.linalg.solve(Z.T @ Z, Z.T @ Y), dtype=np.float64)
        except np.linalg.LinAlgError as err:
            raise ConfigError(f"M* solve singular (ZᵀZ of rank < {B}); use ridge > 0") from err
    return np.asarray(np.linalg.solve(Z.T @ Z + ridge * np.eye(B), Z.T @ Y), dtype=np.float64)


def clip_frobenius_one(M: FloatArray, gamma: float) -> tuple[FloatArray, bool]:
    """Return M rescaled to Frobenius norm γ when it exceeds γ, and whether it was."""
    norm = float(np.sqrt(np.sum(M * M)))
    if norm > gamma:
        return M * (gamma / norm), True
    return M, False


class OnlineAdapter:
    """Algorithm 2 step by step: feed (z_t, y_{t−1}) each control step, get ŷ_t = z_t M back."""

    def __init__(self, config: AdaptationConfig, n_basis: int, n_out: int, m0: FloatArray | None = None) -> None:
        config.check_solvable(n_basis)
        self.config = config
        self.n_basis = n_basis
        self.n_out = n_out
        self.m0 = None if m0 is None else np.array(m0, dtype=np.float64).reshape(n_basis, n_out)
        self.reset()

    def reset(self) -> None:
        """Forget all history (line 1): empty buffers, M = ∅ (or m0), t = 0."""
        cfg = self.config
        self.t = 0
        self.updates = 0
        self.clipped = 0
        self.M: FloatArray | None = None if self.m0 is None else self.m0.copy()
        self._z_prev: FloatArray | None = None
        self._hist_z = np.zeros((cfg.W, self.n_basis))
        self._hist_y = np.zeros((cfg.W, self.n_out))
        self._n_hist = 0
        if cfg.law == "kalman":
            self._m_kf = np.zeros((self.n_basis, self.n_out)) if self.m0 is None else self.m0.copy()
            self._p_kf = cfg.kalman_p0 * np.eye(self.n_basis)

    def step(self, z_t: npt.ArrayLike, y_prev: npt.ArrayLike | None) -> FloatArray:
        """Return ŷ_t for basis z_t, after learning from y_{t−1} (None: no residual was measured)."""
        z = np.asarray(z_t, dtype=np.float64).reshape(self.n_basis)
        cfg = self.config
        if self.t > 0 and y_prev is not None and self._z_prev is not None:
            y = np.asarray(y_prev, dtype=np.float64).reshape(self.n_out)
            if cfg.law == "kalman":
                self._kalman_assimilate(self._z_prev, y)
            else:
                self._hist_z = np.roll(self._hist_z, -1, axis=0)
                self._hist_y = np.roll(self._hist_y, -1, axis=0)
                self._hist_z[-1] = self._z_prev
                self._hist_y[-1] = y
                self._n_hist = min(self._n_hist + 1, cfg.W)
        if self.t > 0 and self.t % cfg.K == 0:
            if cfg.law == "kalman":
                self.M = self._m_kf.copy()
                self.updates += 1
            elif self._n_hist > 0:
                n = self._n_hist
                m_star = solve_mstar_one(self._hist_z[-n:], self._hist_y[-n:], cfg.ridge)
                m_star, was_clipped = clip_frobenius_one(m_star, cfg.gamma)
                self.clipped += int(was_clipped)
                self.M = m_star if self.M is None else cfg.beta * m_star + (1.0 - cfg.beta) * self.M
                self.updates += 1
            if cfg.window is None:  # line 10: the paper empties the buffer; a longer window slides instead
                self._n_hist = 0
        self._z_prev = z
        self.t += 1
        if self.M is None:
            return np.zeros(self.n_out)
        return np.asarray(z @ self.M, dtype=np.float64)

    def _kalman_assimilate(self, z: FloatArray, y: FloatArray) -> None:
        cfg = self.config
        keep = 1.0 - cfg.kalman_forget
        M, P = self._m_kf, self._p_kf
        if keep != 1.0:
            M *= keep
            P *= keep * keep
        P[np.diag_indices_from(P)] += cfg.kalman_q
        pz = P @ z
        gain = pz / (float(z @ pz) + cfg.kalman_r)
        M += np.outer(gain, y - z @ M)
        P -= np.outer(gain, pz)


def adapt_reference(Z: FloatArray, Y: FloatArray, config: AdaptationConfig, m0: FloatArray | None = None) -> FloatArray:
    """Return ŷ (N, J) from running Algorithm 2 one step at a time over a whole log (the reference)."""
    N, B = Z.shape
    adapter = OnlineAdapter(config, B, Y.shape[1], m0)
    out = np.zeros((N, Y.shape[1]))
    for t in range(N):
        out[t] = adapter.step(Z[t], Y[t - 1] if t > 0 else None)
    return out


def adapt_kalman(Z: FloatArray, Y: FloatArray, config: AdaptationConfig, m0: FloatArray | None = None) -> FloatArray:
    """Return ŷ (N, J) of the Kalman law over a log: one rank-one update per sample, M published every K steps."""
    if config.law != "kalman":
        raise ConfigError(f"adapt_kalman needs law 'kalman', got {config.law!r}")
    N, B = Z.shape
    J = Y.shape[1]
    K = config.K
    keep = 1.0 - config.kalman_forget
    q, r = config.kalman_q, config.kalman_r
    M = np.zeros((B, J)) if m0 is None else np.array(m0, dtype=np.float64).reshape(B, J)
    P = config.kalman_p0 * np.eye(B)
    diag = np.diag_indices(B)
    out = np.zeros((N, J))
    published = None if m0 is None else M.copy()
    # The recursion is inherently sequential (P depends on every earlier z); the loop body is
    # five small numpy calls per sample, measured in benchmarks/replay_speed.py.
    for t in range(1, N):
        z = Z[t - 1]
        if keep != 1.0:
            M *= keep
            P *= keep * keep
        P[diag] += q
        pz = P @ z
        gain = pz / (z @ pz + r)
        M += np.outer(gain, Y[t - 1] - z @ M)
        P -= np.outer(gain, pz)
        if t % K == 0:
            published = M.copy()
        if published is not None:
            out[t] = Z[t] @ published
    return out
