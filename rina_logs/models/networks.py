"""Torch networks: the RINA basis Ψ, the discriminator ζ and the Eq. (1) MLP baseline.

Ψ maps normalised x to ``n_basis`` basis functions, the last one the constant 1 (so Ψ(x)M always has a
payload-specific offset). The MLP baseline has Ψ's hidden layers and predicts y (12) directly.
"""

from __future__ import annotations

from collections.abc import Sequence

from rina_logs._optional import requires_extra

with requires_extra("train"):
    import torch
    from torch import nn


def _mlp(d_in: int, hidden: Sequence[int], d_out: int) -> nn.Sequential:
    layers: list[nn.Module] = []
    prev = d_in
    for h in hidden:
        layers += [nn.Linear(prev, h), nn.ReLU()]
        prev = h
    layers.append(nn.Linear(prev, d_out))
    return nn.Sequential(*layers)


class BasisNet(nn.Module):
    """Ψ: x (normalised) -> z, ``n_basis`` functions whose last column is the constant 1."""

    def __init__(self, d_in: int, hidden: Sequence[int], n_basis: int) -> None:
        super().__init__()
        self.net = _mlp(d_in, hidden, n_basis - 1)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """Return z (N, n_basis)."""
        z = self.net(x)
        return torch.cat([z, torch.ones_like(z[:, :1])], dim=1)


class Discriminator(nn.Module):
    """ζ: z -> logits over the training conditions."""

    def __init__(self, n_basis: int, hidden: int, n_conditions: int) -> None:
        super().__init__()
        self.net = _mlp(n_basis, [hidden], n_conditions)

    def forward(self, z: torch.Tensor) -> torch.Tensor:
        """Return condition logits (N, C)."""
        out: torch.Tensor = self.net(z)
        return out


class ResidualMLP(nn.Module):
    """Eq. (1) baseline: x (normalised) -> ŷ (N, n_out) directly."""

    def __init__(self, d_in: int, hidden: Sequence[int], n_out: int) -> None:
        super().__init__()
        self.net = _mlp(d_in, hidden, n_out)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """Return ŷ (N, n_out)."""
        out: torch.Tensor = self.net(x)
        return out


@torch.no_grad()
def init_unit_scale(net: nn.Sequential, x: torch.Tensor) -> float:
    """Rescale a ReLU MLP so its outputs on ``x`` have unit mean std; return the factor applied to the output.

    ReLU is positively homogeneous, so multiplying layer i's weight by f and its bias by f^(i+1) scales the
    output by f^L exactly; f = s^(-1/L) spreads the change over the L layers so none of them jumps past the
    spectral-norm bound. Without it a fresh Ψ outputs ~0.05, M* then needs a norm far above γ and the
    Frobenius clip stalls training for thousands of steps.
    """
    linears = [m for m in net if isinstance(m, nn.Linear)]
    scale = float(net(x).std(dim=0).mean())
    if not scale > 0:
        return 1.0
    f = scale ** (-1.0 / len(linears))
    for i, layer in enumerate(linears):
        layer.weight.mul_(f)
        layer.bias.mul_(f ** (i + 1))
    return 1.0 / scale


@torch.no_grad()
def bound_spectral_norm(module: nn.Module, bound: float) -> None:
    """Rescale every Linear weight W of ``module`` to bound/‖W‖₂ when its spectral norm exceeds ``bound``."""
    for layer in module.modules():
        if isinstance(layer, nn.Linear):
            norm = torch.linalg.matrix_norm(layer.weight, ord=2)
            if norm > bound:
                layer.weight.mul_(bound / norm)


def ridge_mixing(z: torch.Tensor, y: torch.Tensor, ridge: float, gamma: float | None) -> torch.Tensor:
    """Return M* = (ZᵀZ + ρI)⁻¹ZᵀY (n_basis, n_out), scaled to Frobenius norm γ when above it."""
    gram = z.T @ z + ridge * torch.eye(z.shape[1], dtype=z.dtype, device=z.device)
    m = torch.linalg.solve(gram, z.T @ y)
    if gamma is not None:
        norm = torch.linalg.matrix_norm(m)
        if norm > gamma:
            m = m * (gamma / norm)
    out: torch.Tensor = m
    return out
