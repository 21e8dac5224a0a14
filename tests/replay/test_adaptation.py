"""Algorithm 2: the vectorised replay equals the step-by-step law, is causal, and validates its configuration."""

from __future__ import annotations

import numpy as np
import pytest

from rina_logs.errors import ConfigError
from rina_logs.models.adaptation import AdaptationConfig, OnlineAdapter, adapt_kalman, adapt_reference
from rina_logs.models.adaptation_batch import adapt_batch, blend_recurrence


def _data(n: int = 1203, b: int = 16, j: int = 12, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    Z = rng.standard_normal((n, b))
    Z[:, -1] = 1.0
    slow = np.sin(np.linspace(0, 6, n))[:, None] * rng.standard_normal((1, j))
    return Z, 3.0 * slow + rng.standard_normal((n, j))


CONFIGS = [
    AdaptationConfig(),
    AdaptationConfig(ridge=0.01, beta=0.5),
    AdaptationConfig(beta=1.0),
    AdaptationConfig(beta=0.05),
    AdaptationConfig(gamma=0.5, ridge=0.01),  # the clip is active almost every update
    AdaptationConfig(ridge=0.0),  # minimum-norm least squares
    AdaptationConfig(window=12, beta=0.3),  # dual form with a sliding window
    AdaptationConfig(window=20, ridge=0.0),  # plain normal equations (W >= B)
    AdaptationConfig(K=7, window=23),
    AdaptationConfig(K=1, ridge=0.1),
]


@pytest.mark.parametrize("cfg", CONFIGS, ids=lambda c: f"K{c.K}-W{c.W}-b{c.beta}-r{c.ridge}-g{c.gamma}")
def test_batch_equals_step_by_step_reference(cfg: AdaptationConfig) -> None:
    Z, Y = _data()
    ref = adapt_reference(Z, Y, cfg)
    got = adapt_batch(Z, Y, cfg)
    np.testing.assert_allclose(got.yhat, ref, rtol=0, atol=1e-9)
    assert not got.yhat[: cfg.K].any() and got.active[cfg.K] and not got.active[cfg.K - 1]
    assert got.n_updates == (len(Z) - 1) // cfg.K


def test_batch_equals_reference_with_initial_m_and_odd_lengths() -> None:
    Z, Y = _data(n=5000)
    m0 = np.random.default_rng(1).standard_normal((16, 12))
    for n in (2, 5, 6, 1029, 5000):  # shorter than a block, exact blocks, crossing chunk boundaries
        ref = adapt_reference(Z[:n], Y[:n], AdaptationConfig(), m0)
        np.testing.assert_allclose(adapt_batch(Z[:n], Y[:n], AdaptationConfig(), m0).yhat, ref, rtol=0, atol=1e-9)


def test_batch_equals_reference_across_chunks() -> None:
    Z, Y = _data(n=5 * 2 * 1024 + 777)  # more than two chunks of M updates
    for cfg in (AdaptationConfig(), AdaptationConfig(window=9, beta=0.2)):
        np.testing.assert_allclose(adapt_batch(Z, Y, cfg).yhat, adapt_reference(Z, Y, cfg), rtol=0, atol=1e-9)


def test_clip_bounds_every_update_and_counts_them() -> None:
    Z, Y = _data()
    cfg = AdaptationConfig(gamma=0.5, beta=1.0, ridge=0.01)
    adapter = OnlineAdapter(cfg, 16, 12)
    norms = []
    for t in range(len(Z)):
        adapter.step(Z[t], Y[t - 1] if t else None)
        if adapter.M is not None:
            norms.append(np.linalg.norm(adapter.M))
    assert max(norms) <= 0.5 + 1e-12
    assert adapt_batch(Z, Y, cfg).n_clipped == adapter.clipped > 0


def test_causal_future_residuals_do_not_change_past_predictions() -> None:
    Z, Y = _data()
    base = adapt_batch(Z, Y, AdaptationConfig()).yhat
    Y2 = Y.copy()
    t0 = 500
    Y2[t0:] += 100.0
    changed = adapt_batch(Z, Y2, AdaptationConfig()).yhat
    np.testing.assert_array_equal(changed[: t0 + 1], base[: t0 + 1])
    assert np.abs(changed[t0 + 5 :] - base[t0 + 5 :]).max() > 1.0


def test_least_squares_recovers_an_exact_linear_residual() -> None:
    rng = np.random.default_rng(2)
    Z = rng.standard_normal((400, 16))
    M_true = rng.standard_normal((16, 12))
    res = adapt_batch(Z, Z @ M_true, AdaptationConfig(window=20, ridge=0.0, beta=1.0, gamma=np.inf, K=5))
    np.testing.assert_allclose(res.yhat[20:], (Z @ M_true)[20:], atol=1e-8)


def test_kalman_law_matches_its_online_form_and_converges() -> None:
    rng = np.random.default_rng(3)
    Z = rng.standard_normal((3000, 16))
    M_true = rng.standard_normal((16, 12))
    Y = Z @ M_true + 0.01 * rng.standard_normal((3000, 12))
    cfg = AdaptationConfig(law="kalman", kalman_q=1e-6, kalman_r=1e-2, kalman_forget=1e-4)
    fast = adapt_kalman(Z, Y, cfg)
    np.testing.assert_allclose(fast, adapt_reference(Z, Y, cfg), rtol=0, atol=1e-9)
    late = slice(2000, None)
    assert np.sqrt(np.mean((fast[late] - Y[late]) ** 2)) < 0.05 * np.sqrt(np.mean(Y[late] ** 2))
    assert adapt_batch(Z, Y, cfg).method["solve"].startswith("discrete Kalman filter")


def test_blend_recurrence_is_the_beta_filter() -> None:
    rng = np.random.default_rng(4)
    X = rng.standard_normal((100, 7))
    prev = rng.standard_normal(7)
    out = blend_recurrence(X, 0.3, prev)
    m = prev
    for k in range(100):
        m = 0.3 * X[k] + 0.7 * m
        np.testing.assert_allclose(out[k], m, atol=1e-12)


def test_output_says_which_regularisation_was_used() -> None:
    assert AdaptationConfig().solve_method(16) == "ridge rho=1000 over W=5 samples (dual form 5x5)"
    assert "minimum-norm" in AdaptationConfig(ridge=0.0).solve_method(16)
    assert "plain normal equations" in AdaptationConfig(ridge=0.0, window=20).solve_method(16)
    desc = AdaptationConfig(window=12, ridge=0.01).describe(16)
    assert desc["window"] == 12 and desc["ridge"] == 0.01 and desc["K"] == 5


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"K": 0}, r"K must be an integer >= 1, got 0"),
        ({"K": 2.5}, r"K must be an integer >= 1, got 2.5"),
        ({"beta": 0.0}, r"beta must lie in \(0, 1\], got 0.0"),
        ({"beta": 1.5}, r"beta must lie in \(0, 1\], got 1.5"),
        ({"ridge": -1.0}, r"ridge must be a finite number >= 0, got -1.0"),
        ({"gamma": 0.0}, r"gamma must be > 0"),
        ({"window": 3}, r"window must be an integer >= K = 5, got 3"),
        ({"law": "rls"}, r"law 'rls' is unknown; known: ls, kalman"),
        ({"kalman_r": 0.0}, r"kalman_r must be a finite number > 0, got 0.0"),
        ({"kalman_forget": 1.0}, r"kalman_forget must lie in \[0, 1\), got 1.0"),
    ],
)
def test_bad_configuration_is_a_clear_error(kwargs: dict[str, object], match: str) -> None:
    with pytest.raises(ConfigError, match=match):
        AdaptationConfig(**kwargs)


def test_singular_plain_solve_is_a_config_error() -> None:
    Z = np.ones((50, 16))  # every row identical: ZZᵀ has rank 1
    with pytest.raises(ConfigError, match="singular"):
        adapt_batch(Z, np.ones((50, 12)), AdaptationConfig(ridge=0.0))


def _loop_with_unseen_compensation(cfg: AdaptationConfig, steps: int = 5000) -> np.ndarray:
    """Return ŷ (steps, 12) of ``cfg`` in a loop whose residual counts the hips' applied ŷ again (unseen by sensors).

    The closed loop learns y + ŷ(t−1) = p. On a joint whose applied compensation the residual probe cannot see
    (a stance foot's torque that only changes internal contact forces), y stays p and y + ŷ = p + ŷ: there is no
    fixed point, the law integrates. Payload torque p = 2 N·m on every joint, 1.5 N·m of measurement noise.
    """
    rng = np.random.default_rng(0)
    p, unseen = np.full(12, 2.0), np.zeros(12)
    unseen[0::3] = 1.0
    adapter = OnlineAdapter(cfg, 16, 12)
    out, prev = np.zeros((steps, 12)), np.zeros(12)
    for t in range(steps):
        z = np.append(np.abs(rng.normal(0.0, 8.0, 15)) * (1.0 + np.sin(t / 50)), 1.0)  # a trained Ψ's scale
        y_left = None if t == 0 else p + unseen * prev + rng.normal(0.0, 1.5, 12)
        out[t] = prev = adapter.step(z, y_left)
    return out


def test_closed_loop_kalman_forgetting_bounds_what_the_loop_cannot_see() -> None:
    from rina_logs.models.adaptation import CLOSED_LOOP_ADAPTATION

    assert CLOSED_LOOP_ADAPTATION.kalman_forget > 0  # AdaptationConfig()'s 0 made the go1 twin fall at 1.7 s
    kalman = AdaptationConfig(**{**CLOSED_LOOP_ADAPTATION.__dict__, "law": "kalman"})
    bounded = _loop_with_unseen_compensation(kalman)
    windup = _loop_with_unseen_compensation(AdaptationConfig(law="kalman"))
    hips, seen = [0, 3, 6, 9], [1, 2, 4, 5]
    assert np.abs(windup[-500:, hips]).mean() > 20.0  # no forgetting: 2 N·m of payload becomes tens of N·m
    assert np.abs(bounded[-500:, hips]).mean() < 6.0
    assert np.abs(bounded[:, hips]).max() < 0.2 * np.abs(windup[:, hips]).max()
    assert 0.2 < np.abs(bounded[-500:, seen]).mean() < 2.5  # what the loop sees is still learned, not forgotten
