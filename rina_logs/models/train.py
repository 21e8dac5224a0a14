"""Training: RINA Algorithm 1 (Ψ, ζ, per-batch M*) and the Eq. (1) MLP baseline.

Defaults come from the public RINA training code (ARCHITECTURE.md): 16 basis functions incl. a constant,
Ψ hidden 96-128-96 ReLU, ζ hidden 64, batch 2048, lr 9e-4, spectral-norm bound 6, γ = 10, λ = 0.048, ζ
updated with probability 0.5. M* is a ridge solve (ρ = ``ridge``) so a small B_A can never make ZᵀZ
singular. Everything is seeded: the same seed, data and device give the same model.

Three defaults differ from the public code. Measured on the paper-protocol twin data (train 0/5/10 lb
centred, OOD 5/7.5 lb at F/L/FL; ``rina-logs train --threads 1`` then ``rina-logs evaluate``, 1 s window;
RMSE in N·m, mean over conditions):

- ``steps`` 6000 (was 3000): the loss still falls after 3000. B_A 50 at 3000 → 6000 steps: in-distribution
  oracle 0.63 → 0.37, OOD oracle 0.96 → 0.88. 6000 steps of RINA plus 6000 of the MLP take under 2 min on
  two threads (README, "What the figures mean").
- ``adapt_batch`` 500 (public code 50): M* has 16 × 12 = 192 coefficients, and 50 rows fit much of them to
  noise. At 6000 steps (ρ = 1, seed 0), B_A 50 → 500: in-distribution 1 s window 0.45 → 0.36, oracle
  0.37 → 0.28; OOD RINA-Kalman 0.90 → 0.87. Conditions shorter than 2 B_A use half their rows (``adapt_size``).
- ``ridge`` ρ = 200 (was 1): ρ is absolute, i.e. tuned for B_A = 500 rows and the 1 s window of 500 Hz data
  that evaluation fits M on (with the model's ρ). OOD 1 s window, seeds 0 / 1: ρ 1: 1.25 / 1.17, 10: 1.12 /
  1.10, 50: 1.08 / 1.09, 200: 1.01 / 0.98, 1000: 1.00 / 0.96 (MLP 1.01 / 1.01); in-distribution 1 s window
  0.36, 0.32, 0.31, 0.34, 0.41 (seed 0). 200 keeps most of the OOD gain without the in-distribution loss.

γ = 10 stays: with random B_A it clips M* in about 1 % of steps (logged per loss-curve row as ``clipped``,
with the mean ‖M*‖_F as ``m_norm``, and in the summary as ``clipped_fraction``). ``adapt_sampling`` 'window'
(B_A one stretch of consecutive rows of a Run, as evaluation and Algorithm 2 see it) needs γ ≈ 1000: at γ = 10
it clipped 70–90 % of steps and training collapsed. Over seeds (at ρ = 1) it did not beat 'random', so
'random' (Algorithm 1 as written) stays the default.
"""

from __future__ import annotations

import sys
import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from tqdm import tqdm

from rina_logs._optional import requires_extra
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

with requires_extra("train"):
    import torch
    from torch import nn

KINDS: tuple[str, ...] = ("rina", "mlp")
ADAPT_SAMPLING: tuple[str, ...] = ("random", "window")


@dataclass(frozen=True)
class TrainConfig:
    """Every training hyperparameter, validated on construction."""

    kind: str = "rina"
    steps: int = 6000
    seed: int = 0
    hidden: tuple[int, ...] = (96, 128, 96)
    n_basis: int = 16
    disc_hidden: int = 64
    adapt_batch: int = 500
    batch: int = 2048
    lr: float = 9e-4
    disc_lr: float = 9e-4
    spectral_bound: float = 6.0
    gamma: float = 10.0
    lam: float = 0.048
    disc_prob: float = 0.5
    ridge: float = 200.0
    adapt_sampling: str = "random"
    eval_every: int = 0  # steps between loss-curve points; 0: about 50 points (every steps // 50, at most 100)
    device: str = "auto"

    def __post_init__(self) -> None:
        checks: list[tuple[str, bool]] = [
            ("kind", self.kind in KINDS), ("steps", self.steps >= 1),
            ("hidden", len(self.hidden) >= 1 and all(h >= 1 for h in self.hidden)),
            ("n_basis", self.n_basis >= 2), ("disc_hidden", self.disc_hidden >= 1),
            ("adapt_batch", self.adapt_batch >= 1), ("batch", self.batch >= 1), ("lr", self.lr > 0),
            ("disc_lr", self.disc_lr > 0), ("spectral_bound", self.spectral_bound > 0), ("gamma", self.gamma > 0),
            ("lam", self.lam >= 0), ("disc_prob", 0.0 <= self.disc_prob <= 1.0), ("ridge", self.ridge > 0),
            ("adapt_sampling", self.adapt_sampling in ADAPT_SAMPLING),
            ("eval_every", self.eval_every >= 0), ("device", self.device in ("auto", "cpu", "cuda")),
        ]  # fmt: skip
        for name, ok in checks:
            if not ok:
                raise ConfigError(f"training option {name} = {getattr(self, name)!r} is invalid")

    def eval_interval(self) -> int:
        """Return the steps between loss-curve points: ``eval_every``, or for 0 about 50 points over the run."""
        return self.eval_every or max(1, min(100, self.steps // 50))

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
        self.run_of: dict[str, list[torch.Tensor]] = {}
        for s in ("train", "val"):
            x, y, c = ds.arrays(s)
            xt = torch.tensor((x - self.mean) / self.std, dtype=torch.float32, device=device)
            yt = torch.tensor(y / self.y_scale, dtype=torch.float32, device=device)
            idx = [torch.as_tensor(np.flatnonzero(c == k), device=device) for k in range(len(ds.meta.conditions))]
            self.split[s] = (xt, yt, idx)
            run = ds.rows(s)["run"].to_numpy()
            self.run_of[s] = [torch.as_tensor(run[i.cpu().numpy()]) for i in idx]


def _window_starts(run: torch.Tensor, n_a: int) -> torch.Tensor:
    """Return the positions p with rows p .. p+n_a-1 all in one Run (rows are in time order per Run)."""
    if len(run) < n_a:
        return torch.zeros(0, dtype=torch.long)
    same = run[n_a - 1 :] == run[: len(run) - n_a + 1]
    return torch.nonzero(same).flatten()


def _sample_window(
    idx: torch.Tensor, starts: torch.Tensor, n_a: int, n_t: int, gen: torch.Generator
) -> tuple[torch.Tensor, torch.Tensor]:
    """Return (B_A, B_T): B_A ``n_a`` consecutive rows of one Run, B_T drawn from the other rows of ``idx``."""
    p = int(starts[int(torch.randint(len(starts), (1,), generator=gen))])
    n_t = min(n_t, len(idx) - n_a)
    other = torch.randint(len(idx) - n_a, (n_t,), generator=gen)
    other = other + n_a * (other >= p)  # skip the window: B_T never overlaps B_A
    return idx[p : p + n_a], idx[other.to(idx.device)]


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
            if info["train"] < 2:
                raise ConfigError(
                    f"condition {label!r} has {info['train']} train samples; B_A and B_T need at least 2",
                    path=ds.path,
                )


def adapt_size(cfg: TrainConfig, n_rows: int) -> int:
    """Return the B_A size used on a condition of ``n_rows`` rows: ``adapt_batch``, at most half the rows.

    A short condition (a few seconds of sample logs) must still leave rows for B_T, so B_A shrinks there
    instead of failing; the sizes used are recorded in the training summary (``adapt_batch_used``).
    """
    return max(1, min(cfg.adapt_batch, n_rows // 2))


def _val_rina(psi: BasisNet, data: _Data, cfg: TrainConfig, gen: torch.Generator) -> float:
    """Return the validation loss: per condition, M fitted on a random B_A of val, scored on the rest."""
    x, y, idx = data.split["val"]
    errs, count = 0.0, 0
    with torch.no_grad():
        for cidx in idx:
            if len(cidx) < 2:
                continue
            a, rest = _sample(cidx, adapt_size(cfg, len(cidx)), len(cidx), gen)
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
    n_a = [adapt_size(cfg, len(i)) for i in idx]
    starts = [_window_starts(r, n) for r, n in zip(data.run_of["train"], n_a, strict=True)]
    if cfg.adapt_sampling == "window" and any(len(st) == 0 for st in starts):
        short = [ds.meta.conditions[k] for k, st in enumerate(starts) if len(st) == 0]
        raise ConfigError(f"adapt_sampling 'window': conditions {short} have no Run with {cfg.adapt_batch} "
                          "consecutive train samples; lower adapt_batch", path=ds.path)  # fmt: skip
    curves: list[dict[str, float]] = []
    every = cfg.eval_interval()
    acc: dict[str, float] = {"loss": 0.0, "mse": 0.0, "ce": 0.0, "clipped": 0.0, "m_norm": 0.0, "n": 0.0}
    for step in range(1, cfg.steps + 1):
        c = int(torch.randint(n_cond, (1,), generator=gen))
        if cfg.adapt_sampling == "window":
            b_a, b_t = _sample_window(idx[c], starts[c], n_a[c], cfg.batch, gen)
        else:
            b_a, b_t = _sample(idx[c], n_a[c], cfg.batch, gen)
        with torch.no_grad():
            m = ridge_mixing(psi(x[b_a]), y[b_a], cfg.ridge, None)  # Ψ frozen for Line 4
            norm = float(torch.linalg.matrix_norm(m))
            if norm > cfg.gamma:  # Line 5: Frobenius clip
                m = m * (cfg.gamma / norm)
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
        for k, v in (("loss", loss.item()), ("mse", mse.item()), ("ce", disc.item()),
                     ("clipped", float(norm > cfg.gamma)), ("m_norm", norm), ("n", 1.0)):  # fmt: skip
            acc[k] += v
        bar.update(1)
        if step % every == 0 or step == cfg.steps:
            row = {
                "step": float(step),
                **{k: acc[k] / acc["n"] for k in ("loss", "mse", "ce", "clipped", "m_norm")},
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
    every = cfg.eval_interval()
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
        if step % every == 0 or step == cfg.steps:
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
    used = {label: adapt_size(cfg, len(i)) for label, i in zip(ds.meta.conditions, data.split["train"][2], strict=True)}
    per_step = float(np.mean(list(used.values()))) + cfg.batch if cfg.kind == "rina" else cfg.batch
    n_train = len(data.split["train"][0])
    steps_per_row = np.diff([0.0] + [row["step"] for row in result.curves])
    clipped = sum(n * row.get("clipped", 0.0) for n, row in zip(steps_per_row, result.curves, strict=True))
    result.summary = {
        "device": str(device), "seconds": seconds, "cpu_seconds": cpu_seconds, "steps": cfg.steps,
        "clipped_fraction": float(clipped) / cfg.steps,  # share of steps whose M* hit the Frobenius bound γ
        "adapt_batch_used": used if cfg.kind == "rina" else {},
        "train_samples": n_train, "samples_per_s": cfg.steps * min(per_step, n_train) / seconds,
        "torch_threads": torch.get_num_threads(),
        "final": result.curves[-1],
    }  # fmt: skip
    return result
