"""Find the effects in a residual: forward selection by cross-validated error, plausibility, bootstrap errors.

1. Candidates are scored by leave-one-block-out error over the *training* blocks (never the held-out ones),
   with a penalty per coefficient; the best is added while it explains at least ``min_gain`` of the
   training residual and its fit (with everything already chosen) is physically plausible.
2. The chosen set is fitted on all training blocks; parameter uncertainties come from a bootstrap over
   training blocks (a searched delay is re-searched in every resample).
3. The held-out blocks, untouched until here, give each effect's share of the residual and what is left.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
import numpy.typing as npt

from rina_logs.diagnose.design import Design
from rina_logs.diagnose.effects import EFFECTS, Candidate, candidate_key, conflicts
from rina_logs.errors import ConfigError

FloatArray = npt.NDArray[np.float64]


@dataclass(frozen=True)
class SelectionConfig:
    """Knobs of the selection; defaults are physics-agnostic (shares of residual energy)."""

    min_gain: float = 0.03  # an effect must explain >= 3 % of what is left of the training residual (CV) ...
    min_total_gain: float = 0.005  # ... and >= 0.5 % of the whole training residual
    param_penalty: float = 0.002  # share of residual charged per fitted coefficient
    min_torque_rms: float = 0.02  # N*m: an effect whose joint torques are smaller than this is below the noise
    max_effects: int = 6
    n_bootstrap: int = 200
    ridge: float = 1e-8  # relative to the mean diagonal of the normal matrix
    seed: int = 0

    def __post_init__(self) -> None:
        for name in ("min_gain", "min_total_gain", "param_penalty", "ridge"):
            value = getattr(self, name)
            if not 0.0 <= value < 1.0:
                raise ConfigError(f"{name}={value} must be in [0, 1)")
        if self.max_effects < 1 or self.n_bootstrap < 10:
            raise ConfigError(f"max_effects={self.max_effects} must be >= 1 and n_bootstrap={self.n_bootstrap} >= 10")


@dataclass
class FoundEffect:
    """One selected effect: where it acts, its physical parameters ± bootstrap std, its held-out share."""

    candidate: Candidate
    coefficients: list[float]
    params: dict[str, float]
    stderr: dict[str, float]
    heldout_share: float  # share of the held-out residual energy it removes, added in selection order
    cv_gain: float  # cross-validated share of the training residual it removed when selected

    @property
    def label(self) -> str:
        """Return the candidate's label."""
        return self.candidate.label


@dataclass
class Diagnosis:
    """Result of a diagnosis: the effects found, what each explains and what is left unexplained."""

    found: list[FoundEffect]
    heldout_energy_before: float  # weighted residual energy on held-out blocks
    heldout_energy_after: float
    steps: list[dict[str, float | str]] = field(default_factory=list)  # selection log
    rejected: list[dict[str, str]] = field(default_factory=list)  # implausible best candidates and why

    @property
    def unexplained(self) -> float:
        """Return the share of the held-out residual energy left unexplained (1 when nothing was found)."""
        return self.heldout_energy_after / self.heldout_energy_before if self.heldout_energy_before > 0 else 1.0

    @property
    def significant(self) -> bool:
        """Return whether any effect was found."""
        return bool(self.found)


def _sums(design: Design, weights: FloatArray, cols: npt.NDArray[np.int64]) -> tuple[FloatArray, FloatArray, float]:
    """Return (Σ w_b G_b, Σ w_b g_b) restricted to ``cols`` and Σ w_b E_b.

    Sums over all columns are cached for 0/1 block weightings (folds, training, held-out: each serves many
    candidate sets); a bootstrap weighting serves one set, so only its columns are summed.
    """
    if float(weights.max(initial=0.0)) <= 1.0:
        key = weights.tobytes()
        cache = design.cache
        if key not in cache:
            if len(cache) > 64:
                cache.clear()
            cache[key] = (
                np.tensordot(weights, design.gram, axes=1),
                np.tensordot(weights, design.cross, axes=1),
                float(weights @ design.energy),
            )
        gram, rhs, energy = cache[key]
        return gram[np.ix_(cols, cols)], rhs[cols], energy
    used = np.flatnonzero(weights)
    w = weights[used]
    gram = np.tensordot(w, design.gram[used][:, cols][:, :, cols], axes=1)
    return gram, np.tensordot(w, design.cross[used][:, cols], axes=1), float(w @ design.energy[used])


def _solve(design: Design, weights: FloatArray, cols: npt.NDArray[np.int64], ridge: float) -> FloatArray:
    """Return the least-squares coefficients of ``cols``; columns with a fixed coefficient keep it."""
    gram_all, rhs_all, _ = _sums(design, weights, cols)
    fixed = design.fixed[cols]
    free = np.isnan(fixed)
    theta = np.where(free, 0.0, fixed)
    if not free.any():
        return theta
    fi, xi = np.flatnonzero(free), np.flatnonzero(~free)
    gram = gram_all[np.ix_(fi, fi)]
    rhs = rhs_all[fi] - gram_all[np.ix_(fi, xi)] @ theta[xi]
    scale = float(np.mean(np.diag(gram)))
    theta[fi] = np.linalg.solve(gram + ridge * max(scale, 1e-300) * np.eye(fi.size), rhs)
    return theta


def _sse(design: Design, weights: FloatArray, cols: npt.NDArray[np.int64], theta: FloatArray) -> float:
    gram, rhs, energy = _sums(design, weights, cols)
    if not cols.size:
        return energy
    return energy - 2.0 * float(theta @ rhs) + float(theta @ gram @ theta)


def _block_weights(design: Design, blocks: Sequence[int] | npt.NDArray[np.int64]) -> FloatArray:
    w = np.zeros(len(design.energy))
    np.add.at(w, np.asarray(blocks, dtype=np.int64), 1.0)
    return w


def cv_error(design: Design, chosen: Sequence[int], ridge: float) -> float:
    """Return the leave-one-training-block-out squared error of the chosen candidates."""
    cols = design.columns(chosen)
    total = 0.0
    for b in design.train_blocks:
        held = _block_weights(design, [int(b)])
        if not cols.size:
            total += _sse(design, held, cols, np.zeros(0))
            continue
        fit_w = _block_weights(design, [int(x) for x in design.train_blocks if x != b])
        total += _sse(design, held, cols, _solve(design, fit_w, cols, ridge))
    return total


def physical_params(design: Design, chosen: Sequence[int], theta: FloatArray) -> list[dict[str, float]]:
    """Return the physical parameters of each chosen candidate for one coefficient vector."""
    out, start = [], 0
    for c in chosen:
        cand = design.candidates[c]
        eff = EFFECTS[cand.effect]
        coef = theta[start : start + eff.n_coefficients][None, :]
        start += eff.n_coefficients
        out.append({k: float(v[0]) for k, v in eff.physical(coef, cand).items()})
    return out


def joint_torque_rms(
    design: Design, chosen: Sequence[int], theta: FloatArray, slot: int, blocks: npt.NDArray[np.int64]
) -> float:
    """Return the RMS joint torque (N*m) that chosen candidate ``slot`` predicts on the given blocks."""
    start = sum(EFFECTS[design.candidates[c].effect].n_coefficients for c in chosen[:slot])
    cols = design.columns([chosen[slot]])
    coef = theta[start : start + cols.size]
    w = _block_weights(design, blocks)
    gram = np.tensordot(w, design.gram_joints, axes=1)[np.ix_(cols, cols)]
    rows = float(w @ design.n_samples) * 12  # samples x joints
    return float(np.sqrt(max(float(coef @ gram @ coef), 0.0) / max(rows, 1.0)))


def _implausible(design: Design, chosen: Sequence[int], config: SelectionConfig) -> str | None:
    cols = design.columns(chosen)
    theta = _solve(design, _block_weights(design, design.train_blocks), cols, config.ridge)
    for k, (c, params) in enumerate(zip(chosen, physical_params(design, chosen, theta), strict=True)):
        label = design.candidates[c].label
        reason = EFFECTS[design.candidates[c].effect].implausible(params)
        if reason is not None:
            return f"{label}: {reason}"
        rms = joint_torque_rms(design, chosen, theta, k, design.train_blocks)
        if rms < config.min_torque_rms:
            return f"{label}: predicts {rms:.3g} N*m RMS at the joints, below the {config.min_torque_rms:g} N*m floor"
    return None


def select(
    design: Design, config: SelectionConfig
) -> tuple[list[int], list[float], list[dict[str, float | str]], list[dict[str, str]]]:
    """Return (chosen candidate indices, their CV gains, the selection log, rejected candidates)."""
    groups: dict[tuple[str, str], list[int]] = {}
    for i, c in enumerate(design.candidates):
        groups.setdefault(candidate_key(c), []).append(i)
    base = cv_error(design, [], config.ridge)
    current = base
    chosen: list[int] = []
    gains: list[float] = []
    steps: list[dict[str, float | str]] = []
    rejected: list[dict[str, str]] = []
    while len(chosen) < config.max_effects:
        best: tuple[float, int, float] | None = None
        runner_up: tuple[float, str] | None = None
        for members in groups.values():
            if any(conflicts(design.candidates[members[0]], design.candidates[c]) for c in chosen):
                continue
            scored = sorted((cv_error(design, [*chosen, m], config.ridge), m) for m in members)
            cv, m = scored[0]
            n_coef = EFFECTS[design.candidates[m].effect].n_coefficients
            gain = (current - cv) / max(current, 1e-300) - config.param_penalty * n_coef
            if (current - cv) / max(base, 1e-300) < config.min_total_gain:
                gain = min(gain, 0.0)  # too small a part of the whole residual, however much of what is left
            if runner_up is None or gain > runner_up[0]:
                runner_up = (gain, design.candidates[m].label)
            if best is not None and gain <= best[0]:
                continue
            reason = _implausible(design, [*chosen, m], config) if gain >= config.min_gain else None
            if reason is not None:
                rejected.append({"candidate": design.candidates[m].label, "reason": reason})
                continue
            best = (gain, m, cv)
        if best is None or best[0] < config.min_gain:
            steps.append(
                {
                    "step": len(chosen) + 1,
                    "stop": "no candidate explains enough of the residual",
                    "best_gain": 0.0 if runner_up is None else runner_up[0],
                    "best_candidate": "" if runner_up is None else runner_up[1],
                }
            )
            break
        gain, m, cv = best
        chosen.append(m)
        gains.append(gain)
        current = cv
        steps.append(
            {"step": len(chosen), "added": design.candidates[m].label, "cv_gain": gain, "cv_error_share": cv / base}
        )
    return chosen, gains, steps, rejected


def _refine_delay(design: Design, chosen: list[int], slot: int, weights: FloatArray, ridge: float) -> tuple[int, float]:
    """Return (best delay option, delay in s refined by a parabola through the error around the best option)."""
    options = [i for i, c in enumerate(design.candidates) if c.effect == "command_delay"]
    errs = []
    for o in options:
        trial = [*chosen[:slot], o, *chosen[slot + 1 :]]
        cols = design.columns(trial)
        errs.append(_sse(design, weights, cols, _solve(design, weights, cols, ridge)))
    k = int(np.argmin(errs))
    d = np.array([design.candidates[o].option for o in options])
    if k == 0 and len(options) > 1:  # below the grid lies delay 0: the fit without the delay's column
        rest = design.columns([*chosen[:slot], *chosen[slot + 1 :]])
        e0 = _sse(design, weights, rest, _solve(design, weights, rest, ridge))
        denom = e0 - 2 * errs[0] + errs[1]
        if denom > 0:  # parabola through (0, e0), (d0, e_0), (2 d0, e_1) on the uniform grid
            shift = 0.5 * (e0 - errs[1]) / denom
            return options[0], float(d[0] + np.clip(shift, -0.5, 0.5) * d[0])
    if 0 < k < len(options) - 1:
        e0, e1, e2 = errs[k - 1], errs[k], errs[k + 1]
        denom = e0 - 2 * e1 + e2
        shift = 0.5 * (e0 - e2) / denom if denom > 0 else 0.0
        return options[k], float(d[k] + np.clip(shift, -0.5, 0.5) * (d[k + 1] - d[k]))
    return options[k], float(d[k])


def diagnose_design(design: Design, config: SelectionConfig | None = None) -> Diagnosis:
    """Return the Diagnosis of a Design: selection on training blocks, bootstrap, held-out shares."""
    config = config or SelectionConfig()
    chosen, gains, steps, rejected = select(design, config)
    train_w = _block_weights(design, design.train_blocks)
    test_w = _block_weights(design, design.test_blocks)
    delay_slot = next((i for i, c in enumerate(chosen) if design.candidates[c].effect == "command_delay"), None)
    delay_s = None
    if delay_slot is not None:
        best, delay_s = _refine_delay(design, chosen, delay_slot, train_w, config.ridge)
        chosen[delay_slot] = best
    cols = design.columns(chosen)
    theta = _solve(design, train_w, cols, config.ridge)
    point = physical_params(design, chosen, theta)
    samples = _bootstrap(design, chosen, delay_slot, config)
    before = _sse(design, test_w, np.zeros(0, dtype=np.int64), np.zeros(0))
    found: list[FoundEffect] = []
    previous = before
    start = 0
    for k, c in enumerate(chosen):
        prefix = chosen[: k + 1]
        pcols = design.columns(prefix)
        after_k = _sse(design, test_w, pcols, _solve(design, train_w, pcols, config.ridge))
        n_coef = EFFECTS[design.candidates[c].effect].n_coefficients
        params = dict(point[k])
        if k == delay_slot and delay_s is not None:
            params["delay_ms"] = delay_s * 1e3
        stderr = {name: float(np.nanstd(samples[k][name])) for name in params}
        found.append(
            FoundEffect(
                candidate=design.candidates[c],
                coefficients=[float(x) for x in theta[start : start + n_coef]],
                params=params,
                stderr=stderr,
                heldout_share=(previous - after_k) / before if before > 0 else 0.0,
                cv_gain=gains[k],
            )
        )
        previous = after_k
        start += n_coef
    after = _sse(design, test_w, cols, theta) if chosen else before
    return Diagnosis(
        found=found, heldout_energy_before=before, heldout_energy_after=after, steps=steps, rejected=rejected
    )


def _bootstrap(
    design: Design, chosen: list[int], delay_slot: int | None, config: SelectionConfig
) -> list[dict[str, FloatArray]]:
    """Return, per chosen candidate, each physical parameter over bootstrap resamples of the training blocks."""
    rng = np.random.default_rng(config.seed)
    train = design.train_blocks
    rows: list[list[dict[str, float]]] = []
    for _ in range(config.n_bootstrap if chosen else 0):
        w = _block_weights(design, rng.choice(train, size=train.size, replace=True))
        trial = list(chosen)
        delay_s = None
        if delay_slot is not None:
            trial[delay_slot], delay_s = _refine_delay(design, trial, delay_slot, w, config.ridge)
        cols = design.columns(trial)
        params = physical_params(design, trial, _solve(design, w, cols, config.ridge))
        if delay_slot is not None and delay_s is not None:
            params[delay_slot]["delay_ms"] = delay_s * 1e3
        rows.append(params)
    return [
        {name: np.array([r[k][name] for r in rows]) for name in (rows[0][k] if rows else {})}
        for k in range(len(chosen))
    ]
