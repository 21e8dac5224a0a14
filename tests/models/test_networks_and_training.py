"""Networks and Algorithm 1: constant basis, spectral bound, ridge/clip of M*, determinism, validation."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from rina_logs.datasets import Dataset
from rina_logs.errors import ConfigError
from rina_logs.models.networks import BasisNet, bound_spectral_norm, init_unit_scale, ridge_mixing
from rina_logs.models.train import TrainConfig, train


def test_basis_has_a_constant_last_column() -> None:
    z = BasisNet(45, (96, 128, 96), 16)(torch.randn(7, 45))
    assert z.shape == (7, 16)
    torch.testing.assert_close(z[:, -1], torch.ones(7))


def test_spectral_bound_rescales_only_layers_above_it() -> None:
    net = BasisNet(10, (32, 32), 8)
    with torch.no_grad():
        net.net[0].weight.mul_(50.0)
    small = net.net[2].weight.detach().clone()
    bound_spectral_norm(net, 6.0)
    assert float(torch.linalg.matrix_norm(net.net[0].weight.detach(), ord=2)) == pytest.approx(6.0, rel=1e-5)
    assert float(torch.linalg.matrix_norm(small, ord=2)) < 6.0
    torch.testing.assert_close(net.net[2].weight, small)


def test_unit_scale_init_is_an_exact_output_scaling() -> None:
    torch.manual_seed(0)
    net = BasisNet(12, (16, 16, 16), 6).net
    x = torch.randn(500, 12)
    before = net(x).detach()
    factor = init_unit_scale(net, x)
    after = net(x).detach()
    torch.testing.assert_close(after, before * factor, rtol=1e-4, atol=1e-6)
    assert float(after.std(dim=0).mean()) == pytest.approx(1.0, rel=1e-4)


def test_ridge_solve_is_regular_with_fewer_samples_than_basis_functions() -> None:
    z, y = torch.randn(5, 16, dtype=torch.float64), torch.randn(5, 12, dtype=torch.float64)
    m = ridge_mixing(z, y, 1e-3, None)
    assert torch.isfinite(m).all() and m.shape == (16, 12)
    expected = np.linalg.solve(z.numpy().T @ z.numpy() + 1e-3 * np.eye(16), z.numpy().T @ y.numpy())
    np.testing.assert_allclose(m.numpy(), expected, rtol=1e-8)
    clipped = ridge_mixing(z, y * 1e3, 1e-3, 10.0)
    assert float(torch.linalg.matrix_norm(clipped)) == pytest.approx(10.0)


def test_training_is_deterministic_and_bounded(dataset: Dataset, tiny: dict[str, object]) -> None:
    cfg = TrainConfig(kind="rina", steps=12, seed=5, **tiny)  # type: ignore[arg-type]
    a, b = train(dataset, cfg, progress=False), train(dataset, cfg, progress=False)
    for key, value in a.nets["psi"].state_dict().items():
        torch.testing.assert_close(value, b.nets["psi"].state_dict()[key], rtol=0, atol=0)
    for layer in a.nets["psi"].net:
        if isinstance(layer, torch.nn.Linear):
            assert float(torch.linalg.matrix_norm(layer.weight.detach(), ord=2)) <= cfg.spectral_bound * (1 + 1e-5)
    other = train(dataset, TrainConfig(kind="rina", steps=12, seed=6, **tiny), progress=False)  # type: ignore[arg-type]
    assert not torch.equal(other.nets["psi"].net[0].weight, a.nets["psi"].net[0].weight)
    assert a.mixing["M_train"].shape == (3, 16, 12)
    assert a.summary["samples_per_s"] > 0 and a.curves[-1]["step"] == 12


def test_training_learns_the_residual(models: dict[str, object], dataset: Dataset) -> None:
    # a short run already explains a good part of the validation residual (y in units of its std)
    _, y, _ = dataset.arrays("val")
    zero = float(((y / np.asarray(dataset.meta.normalisation["y_std"])) ** 2).sum(1).mean())
    for kind, model in models.items():
        final = model.config["training"]["final"]  # type: ignore[attr-defined]
        assert final["val_mse"] < 0.75 * zero, kind


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"kind": "gp"}, "kind = 'gp' is invalid"),
        ({"steps": 0}, "steps = 0 is invalid"),
        ({"disc_prob": 1.5}, "disc_prob = 1.5 is invalid"),
        ({"ridge": 0.0}, "ridge = 0.0 is invalid"),
        ({"gamma": -1.0}, "gamma = -1.0 is invalid"),
        ({"device": "tpu"}, "device = 'tpu' is invalid"),
    ],
)
def test_config_is_validated(kwargs: dict[str, object], message: str) -> None:
    with pytest.raises(ConfigError, match=message):
        TrainConfig(**kwargs)  # type: ignore[arg-type]


def test_rina_needs_two_conditions(ood_dataset: Dataset) -> None:
    with pytest.raises(ConfigError, match=r"RINA needs >= 2 payload conditions.*\['7\.5lb_FL'\]"):
        train(ood_dataset, TrainConfig(kind="rina", steps=1), progress=False)


def test_cuda_request_without_cuda_is_a_clear_error(dataset: Dataset) -> None:
    if torch.cuda.is_available():
        pytest.skip("this machine has CUDA")
    with pytest.raises(ConfigError, match="device 'cuda' asked for but torch sees no CUDA device"):
        train(dataset, TrainConfig(kind="mlp", steps=1, device="cuda"), progress=False)


def test_window_sampling_takes_consecutive_rows_of_one_run_disjoint_from_b_t() -> None:
    from rina_logs.models.train import _sample_window, _window_starts

    run = torch.tensor([0] * 8 + [1] * 12)
    idx = torch.arange(20) + 100
    starts = _window_starts(run, 5)
    assert starts.tolist() == [0, 1, 2, 3, *range(8, 16)]  # a window never straddles two Runs
    gen = torch.Generator().manual_seed(0)
    for _ in range(50):
        b_a, b_t = _sample_window(idx, starts, 5, 30, gen)
        assert torch.equal(torch.diff(b_a), torch.ones(4, dtype=b_a.dtype))
        assert len(set(run[b_a - 100].tolist())) == 1
        assert len(b_t) == 15 and not set(b_t.tolist()) & set(b_a.tolist())
    assert len(_window_starts(run, 21)) == 0


def test_clip_share_of_m_star_is_logged(dataset: Dataset, tiny: dict[str, object]) -> None:
    base = {**tiny, "kind": "rina", "steps": 6, "eval_every": 3}
    tight = train(dataset, TrainConfig(gamma=1e-3, **base), progress=False)  # type: ignore[arg-type]
    assert tight.summary["clipped_fraction"] == 1.0
    assert all(row["clipped"] == 1.0 and row["m_norm"] > 1e-3 for row in tight.curves)
    loose = train(dataset, TrainConfig(gamma=1e6, adapt_sampling="window", **base), progress=False)  # type: ignore[arg-type]
    assert loose.summary["clipped_fraction"] == 0.0 and np.isfinite(loose.curves[-1]["val_mse"])


def test_adapt_sampling_is_validated() -> None:
    with pytest.raises(ConfigError, match="adapt_sampling = 'block' is invalid"):
        TrainConfig(adapt_sampling="block")


def test_b_a_is_capped_at_half_of_a_short_condition(dataset: Dataset, tiny: dict[str, object]) -> None:
    from rina_logs.models.train import adapt_size

    assert adapt_size(TrainConfig(adapt_batch=500), 225) == 112 and adapt_size(TrainConfig(), 5000) == 500
    cfg = TrainConfig(kind="rina", steps=2, **{**tiny, "adapt_batch": 100_000})  # type: ignore[arg-type]
    result = train(dataset, cfg, progress=False)
    rows = {label: info["train"] for label, info in dataset.meta.condition_info.items()}
    assert result.summary["adapt_batch_used"] == {label: n // 2 for label, n in rows.items()}
    assert np.isfinite(result.curves[-1]["val_mse"])
