"""Training: RINA Algorithm 1 (Ψ, ζ, per-batch M*) and the Eq. (1) MLP baseline.

Defaults come from the public RINA training code (ARCHITECTURE.md): 16 basis functions incl. a constant,
Ψ hidden 96-128-96 ReLU, ζ hidden 64, adaptation batch 50, batch 2048, lr 9e-4, spectral-norm bound 6,
γ = 10, λ = 0.048, ζ updated with probability 0.5. M* is a ridge solve (ρ = ``ridge``) so a small B_A can
never make ZᵀZ singular. Everything is seeded: the same seed, data and device give the same model.
"""

from __future__ import annotations

import sys
import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import torch
from torch import nn
from tqdm import tqdm

from rina_logs.datasets import Dataset
from rina_logs.errors import ConfigError
from rina_logs.models.networks import (
    BasisNet,
    Discriminator,
    ResidualMLP,
    bound_spectral_norm,
    init_unit_scale,
    ridge_mixing,
)  # fmt: skip

KINDS: tuple[str, ...] = ("rina", "mlp")


@dataclass(frozen=True)
class TrainConfig:
    """Every training hyperparameter, validated on construction."""

    kind: str = "rina"
    steps: int = 3000
    seed: int = 0
    hidden: tuple[int, ...] = (96, 128, 96)
    n_basis: int = 16
    disc_hidden: int = 64
    adapt_batch: int = 50
    batch: int = 2048
    lr: float = 9e-4
    disc_lr: float = 9e-4
    spectral_bound: float = 6.0
    gamma: float = 10.0
    lam: float = 0.048
    disc_prob: float = 0.5
    ridge: float = 1.0
    eval_every: int = 100
    device: str = "auto"

    def __post_init__(self) -> None:
        checks: list[tuple[str, bool]] = [
            ("kind", self.kind in KINDS), ("steps", self.steps >= 1),
            ("hidden", len(self.hidden) >= 1 and all(h >= 1 for h in self.hidden)),
            ("n_basis", self.n_basis >= 2), ("disc_hidden", self.disc_hidden >= 1),
            ("adapt_batch", self.adapt_batch >= 1), ("batch", self.batch >= 1), ("lr", self.lr > 0),
            ("disc_lr", self.disc_lr > 0), ("spectral_bound", self.spectral_bound > 0), ("gamma", self.gamma > 0),
            ("lam", self.lam >= 0), ("disc_prob", 0.0 <= self.disc_prob <= 1.0), ("ridge", self.ridge > 0),
            ("eval_every", self.eval_every >= 1), ("device", self.device in ("auto", "cpu", "cuda")),
        ]  # fmt: skip
        for name, ok in checks:
            if not ok:
                raise ConfigError(f"training option {name} = {getattr(self, name)!r} is invalid")

    def resolved_device(self) -> torch.device:
        """Return the torch device: CUDA when asked or (auto) present, else CPU."""
        if self.device == "cuda" and not torch.cuda.is_available():
            raise ConfigError("device 'cuda' asked for but torch sees no CUDA device")
        use_cuda = self.device == "cuda" or (self.device == "auto" and torch.cuda.is_available())
        return torch.device("cuda" if use_cuda else "cpu")


@dataclass
class TrainResult:
    """What training produced: networks (on CPU), loss curves, per-condition M and a summary."""

    config: TrainConfig
    nets: dict[str, nn.Module]
    curves: list[dict[str, float]]
    mixing: dict[str, np.ndarray] = field(default_factory=dict)  # 'M_train' (C, k, 12), 'M_all' (k, 12)
    summary: dict[str, Any] = field(default_factory=dict)


class _Data:
    """Normalised train/val tensors on the training device, indexed by condition."""

    def __init__(self, ds: Dataset, device: torch.device) -> None:
        norm = ds.meta.normalisation
        self.mean = np.asarray(norm["x_mean"])
        self.std = np.asarray(norm["x_std"])
        self.y_scale = np.asarray(norm["y_std"])  # train on y/σ_y so γ and the loss are unit-free
        self.split: dict[str, tuple[torch.Tensor, torch.Tensor, list[torch.Tensor]]] = {}
        for s in ("train", "val"):
            x, y, c = ds.arrays(s)
            xt = torch.tensor((x - self.mean) / self.std, dtype=torch.float32, device=device)
            yt = torch.tensor(y / self.y_scale, dtype=torch.float32, device=device)
            idx = [torch.as_tensor(np.flatnonzero(c == k), device=device) for k in range(len(ds.meta.conditions))]
            self.split[s] = (xt, yt, idx)


def _sample(idx: torch.Tensor, n_a: int, n_t: int, gen: torch.Generator) -> tuple[torch.Tensor, torch.Tensor]:
    """Return disjoint index sets (B_A, B_T) drawn without replacement from ``idx``."""
    n_t = min(n_t, len(idx) - n_a)
    pick = idx[torch.randperm(len(idx), generator=gen, device="cpu")[: n_a + n_t].to(idx.device)]
    return pick[:n_a], pick[n_a:]


def _check_data(ds: Dataset, cfg: TrainConfig) -> None:
    if cfg.kind == "rina":
        if len(ds.meta.conditions) < 2:
            raise ConfigError(
                f"RINA needs >= 2 payload conditions to train its discriminator; got {ds.meta.conditions}", path=ds.path
            )
        for label, info in ds.meta.condition_info.items():
            if info["train"] < cfg.adapt_batch + 1:
                raise ConfigError(
                    f"condition {label!r} has {info['train']} train samples; need > adapt_batch ({cfg.adapt_batch})",
                    path=ds.path,
                )


def _val_rina(psi: BasisNet, data: _Data, cfg: TrainConfig, gen: torch.Generator) -> float:
    """Return the validation loss: per condition, M fitted on a random B_A of val, scored on the rest."""
    x, y, idx = data.split["val"]
    errs, count = 0.0, 0
    with torch.no_grad():
        for cidx in idx:
            if len(cidx) <= cfg.adapt_batch:
                continue
            a, rest = _sample(cidx, cfg.adapt_batch, len(cidx), gen)
            m = ridge_mixing(psi(x[a]), y[a], cfg.ridge, cfg.gamma)
            errs += float(((y[rest] - psi(x[rest]) @ m) ** 2).sum())
            count += len(rest)
    return errs / count if count else float("nan")


def _train_rina(ds: Dataset, cfg: TrainConfig, data: _Data, device: torch.device, bar: Any) -> TrainResult:
    d_in, n_cond = len(ds.meta.feature_names), len(ds.meta.conditions)
    psi = BasisNet(d_in, cfg.hidden, cfg.n_basis).to(device)
    zeta = Discriminator(cfg.n_basis, cfg.disc_hidden, n_cond).to(device)
    x, y, idx = data.split["train"]
    init_unit_scale(psi.net, x[torch.randperm(len(x), generator=torch.Generator().manual_seed(cfg.seed))[:4096]])
    opt_psi = torch.optim.Adam(psi.parameters(), lr=cfg.lr)
    opt_zeta = torch.optim.Adam(zeta.parameters(), lr=cfg.disc_lr)
    ce = nn.CrossEntropyLoss()
    gen = torch.Generator().manual_seed(cfg.seed + 1)
    val_gen = torch.Generator().manual_seed(cfg.seed + 2)
    curves: list[dict[str, float]] = []
    acc: dict[str, float] = {"loss": 0.0, "mse": 0.0, "ce": 0.0, "n": 0.0}
    for step in range(1, cfg.steps + 1):
        c = int(torch.randint(n_cond, (1,), generator=gen))
        b_a, b_t = _sample(idx[c], cfg.adapt_batch, cfg.batch, gen)
        with torch.no_grad():
            m = ridge_mixing(psi(x[b_a]), y[b_a], cfg.ridge, cfg.gamma)  # Ψ frozen for Line 4
        z = psi(x[b_t])
        target = torch.full((len(b_t),), c, dtype=torch.long, device=device)
        mse = ((y[b_t] - z @ m) ** 2).sum(dim=1).mean()
        disc = ce(zeta(z), target)
        loss = mse - cfg.lam * disc
        opt_psi.zero_grad(set_to_none=True)
        loss.backward()
        opt_psi.step()
        bound_spectral_norm(psi, cfg.spectral_bound)
        if float(torch.rand((1,), generator=gen)) <= cfg.disc_prob:
            opt_zeta.zero_grad(set_to_none=True)
            ce(zeta(z.detach()), target).backward()
            opt_zeta.step()
        for k, v in (("loss", loss.item()), ("mse", mse.item()), ("ce", disc.item()), ("n", 1.0)):
            acc[k] += v
        bar.update(1)
        if step % cfg.eval_every == 0 or step == cfg.steps:
            row = {
                "step": float(step),
                **{k: acc[k] / acc["n"] for k in ("loss", "mse", "ce")},
                "val_mse": _val_rina(psi, data, cfg, val_gen),
            }
            curves.append(row)
            bar.set_postfix(mse=f"{row['mse']:.3f}", val=f"{row['val_mse']:.3f}")
            acc = dict.fromkeys(acc, 0.0)
    psi, zeta = psi.cpu().eval(), zeta.cpu().eval()
    return TrainResult(cfg, {"psi": psi, "zeta": zeta}, curves, mixing=_fit_mixing(psi, data, n_cond, cfg))


def _fit_mixing(psi: BasisNet, data: _Data, n_cond: int, cfg: TrainConfig) -> dict[str, np.ndarray]:
    """Return each training condition's M (fitted on all its train samples) and one M over all, in N·m units."""
    x, y, idx = data.split["train"]
    x, y, idx = x.cpu(), y.cpu(), [i.cpu() for i in idx]
    with torch.no_grad():
        z = psi(x)
        per = [ridge_mixing(z[i], y[i], cfg.ridge, None).numpy() for i in idx]
        both = ridge_mixing(z, y, cfg.ridge, None).numpy()
    scale = data.y_scale  # the fits ran on y/σ_y; M maps Ψ(x) to y itself
    return {"M_train": np.stack(per).astype(np.float64) * scale, "M_all": both.astype(np.float64) * scale}


def _train_mlp(ds: Dataset, cfg: TrainConfig, data: _Data, device: torch.device, bar: Any) -> TrainResult:
    net = ResidualMLP(len(ds.meta.feature_names), cfg.hidden, len(ds.meta.joints)).to(device)
    opt = torch.optim.Adam(net.parameters(), lr=cfg.lr)
    gen = torch.Generator().manual_seed(cfg.seed + 1)
    x, y, _ = data.split["train"]
    xv, yv, _ = data.split["val"]
    curves: list[dict[str, float]] = []
    total, n = 0.0, 0
    for step in range(1, cfg.steps + 1):
        b = torch.randint(len(x), (min(cfg.batch, len(x)),), generator=gen).to(device)
        mse = ((y[b] - net(x[b])) ** 2).sum(dim=1).mean()
        opt.zero_grad(set_to_none=True)
        mse.backward()
        opt.step()
        bound_spectral_norm(net, cfg.spectral_bound)
        total, n = total + mse.item(), n + 1
        bar.update(1)
        if step % cfg.eval_every == 0 or step == cfg.steps:
            with torch.no_grad():
                val = float(((yv - net(xv)) ** 2).sum(dim=1).mean()) if len(xv) else float("nan")
            curves.append(
                {"step": float(step), "loss": total / n, "mse": total / n, "ce": float("nan"), "val_mse": val}
            )
            bar.set_postfix(mse=f"{total / n:.3f}", val=f"{val:.3f}")
            total, n = 0.0, 0
    return TrainResult(cfg, {"mlp": net.cpu().eval()}, curves)


def train(ds: Dataset, cfg: TrainConfig, *, progress: bool | None = None) -> TrainResult:
    """Return the trained networks for ``cfg.kind`` on dataset ``ds`` (seeded, CPU or CUDA)."""
    _check_data(ds, cfg)
    device = cfg.resolved_device()
    torch.manual_seed(cfg.seed)
    data = _Data(ds, device)
    start, cpu_start = time.perf_counter(), time.process_time()
    disable = not sys.stderr.isatty() if progress is None else not progress
    with tqdm(total=cfg.steps, desc=f"train {cfg.kind}", unit="step", disable=disable, leave=False) as bar:
        result = (_train_rina if cfg.kind == "rina" else _train_mlp)(ds, cfg, data, device, bar)
    seconds = time.perf_counter() - start
    cpu_seconds = time.process_time() - cpu_start  # all threads; wall time depends on how busy the machine is
    per_step = cfg.adapt_batch + cfg.batch if cfg.kind == "rina" else cfg.batch
    n_train = len(data.split["train"][0])
    result.summary = {
        "device": str(device), "seconds": seconds, "cpu_seconds": cpu_seconds, "steps": cfg.steps,
        "train_samples": n_train, "samples_per_s": cfg.steps * min(per_step, n_train) / seconds,
        "torch_threads": torch.get_num_threads(),
        "final": result.curves[-1],
    }  # fmt: skip
    return result
