"""The least-squares design of a diagnosis: every candidate's projected regressor, reduced to per-block Gram sums.

Time is cut into contiguous blocks; every third block (by default) is held out and never fitted on. Per block
we keep ``Aᵀ W A``, ``Aᵀ W r`` and ``rᵀ W r`` over all candidate columns (W: one weight per row of r, the
inverse of that row's mean square on the training blocks, so force and torque rows count alike). Any subset
of candidates, any fold and any bootstrap resample is then a small dense solve.
"""

from __future__ import annotations

import itertools
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
import numpy.typing as npt
from scipy.linalg import blas

from rina_logs.diagnose.effects import EFFECTS, Candidate
from rina_logs.diagnose.regressors import DynamicsTerms
from rina_logs.errors import ConfigError

FloatArray = npt.NDArray[np.float64]
IntArray = npt.NDArray[np.int64]


@dataclass(frozen=True)
class SplitConfig:
    """How time is cut into blocks and which blocks are held out."""

    n_blocks: int = 12
    test_every: int = 3  # block b is held out when b % test_every == test_every - 1

    def __post_init__(self) -> None:
        if self.n_blocks < 6:
            raise ConfigError(f"n_blocks={self.n_blocks} is too few; use at least 6")
        if not 2 <= self.test_every <= self.n_blocks // 2:
            raise ConfigError(f"test_every={self.test_every} must be in [2, n_blocks/2]")


@dataclass
class Design:
    """Per-block Gram sums over every candidate column, plus the split and row weights."""

    candidates: list[Candidate]
    slices: list[slice]  # columns of each candidate
    gram: FloatArray  # (B, P, P)
    cross: FloatArray  # (B, P)
    energy: FloatArray  # (B,)
    weights: FloatArray  # (nv,)
    gram_joints: FloatArray  # (B, P, P) unweighted, joint rows only, within each candidate's own columns
    block_of_sample: IntArray  # (N,)
    train_blocks: IntArray
    test_blocks: IntArray
    n_samples: IntArray = field(default_factory=lambda: np.zeros(0, dtype=np.int64))  # (B,)
    fixed: FloatArray = field(default_factory=lambda: np.zeros(0))  # (P,) value of a fixed coefficient, NaN if free
    cache: dict[bytes, tuple[FloatArray, FloatArray, float]] = field(default_factory=dict, repr=False)

    def columns(self, chosen: Sequence[int]) -> IntArray:
        """Return the column indices of the chosen candidates, concatenated."""
        if not chosen:
            return np.zeros(0, dtype=np.int64)
        return np.concatenate([np.arange(self.slices[c].start, self.slices[c].stop) for c in chosen])


def _fixed_values(candidates: Sequence[Candidate]) -> FloatArray:
    values: list[float] = []
    for c in candidates:
        eff = EFFECTS[c.effect]
        values += list(eff.fixed) if eff.fixed else [np.nan] * eff.n_coefficients
    return np.asarray(values, dtype=np.float64)


def split_blocks(n: int, config: SplitConfig) -> tuple[IntArray, IntArray, IntArray]:
    """Return (block of each sample, training blocks, held-out blocks) for n time-ordered samples."""
    block = (np.arange(n) * config.n_blocks // n).astype(np.int64)
    ids = np.arange(config.n_blocks)
    test = ids[ids % config.test_every == config.test_every - 1]
    train = ids[ids % config.test_every != config.test_every - 1]
    return block, train.astype(np.int64), test.astype(np.int64)


def candidate_columns(terms: DynamicsTerms, cand: Candidate, rows: IntArray | None = None) -> FloatArray:
    """Return P Φ (n, nv, p) of one candidate, over all samples or the given rows."""
    sub = terms if rows is None else subset_terms(terms, rows)
    return np.asarray(sub.project(EFFECTS[cand.effect].regressor(sub, cand)), dtype=np.float64)


def subset_terms(terms: DynamicsTerms, rows: IntArray) -> DynamicsTerms:
    """Return the DynamicsTerms of some samples (history kept whole, for time-shifted signals)."""
    m = terms.motion
    fields = {k: getattr(m, k)[rows] for k in m.__dataclass_fields__ if k != "sources"}
    motion = type(m)(**fields, sources=m.sources)
    return DynamicsTerms(
        robot=terms.robot,
        motion=motion,
        tau_nominal=terms.tau_nominal[rows],
        projector=terms.projector[rows],
        regressor_trunk=terms.regressor_trunk[rows],
        regressor_links=terms.regressor_links[rows],
        residual=terms.residual[rows],
        history_t=terms.history_t,
        history_tau_cmd=terms.history_tau_cmd,
        command_shift_s=terms.command_shift_s,
    )


def row_weights(residual: FloatArray, train_rows: npt.NDArray[np.bool_]) -> FloatArray:
    """Return one weight per row of r: the inverse of its mean square on the training samples."""
    ms = np.mean(residual[train_rows] ** 2, axis=0)
    floor = 1e-9 * max(float(ms.max()), 1e-12)
    return np.asarray(1.0 / np.maximum(ms, floor), dtype=np.float64)


def _gram(a: FloatArray) -> FloatArray:
    """Return aᵀ a through BLAS syrk (half the work of a general product)."""
    upper = blas.dsyrk(1.0, np.asfortranarray(a), trans=1)
    return np.asarray(np.triu(upper) + np.triu(upper, 1).T, dtype=np.float64)


def build_design(terms: DynamicsTerms, candidates: Sequence[Candidate], split: SplitConfig) -> Design:
    """Return the Design of these candidates on these terms (one block of samples in memory at a time)."""
    n = len(terms)
    block, train, test = split_blocks(n, split)
    weights = row_weights(terms.residual, np.isin(block, train))
    sqrt_w = np.sqrt(weights)
    widths = [EFFECTS[c.effect].n_coefficients for c in candidates]
    edges = np.concatenate([[0], np.cumsum(widths)]).astype(int)
    slices = [slice(int(a), int(b)) for a, b in itertools.pairwise(edges)]
    n_cols = int(edges[-1])
    gram = np.zeros((split.n_blocks, n_cols, n_cols))
    cross = np.zeros((split.n_blocks, n_cols))
    energy = np.zeros(split.n_blocks)
    gram_joints = np.zeros((split.n_blocks, n_cols, n_cols))
    joint_rows = np.asarray(terms.robot.v_index)
    counts = np.zeros(split.n_blocks, dtype=np.int64)
    for b in range(split.n_blocks):
        rows = np.flatnonzero(block == b)
        counts[b] = rows.size
        sub = subset_terms(terms, rows)
        cols = np.empty((rows.size, terms.residual.shape[1], n_cols))
        for cand, sl in zip(candidates, slices, strict=True):
            cols[:, :, sl] = sub.project(EFFECTS[cand.effect].regressor(sub, cand))
        for sl in slices:  # only each candidate's own block is needed (its predicted joint torque)
            aj = cols[:, joint_rows, sl].reshape(-1, sl.stop - sl.start)
            gram_joints[b, sl, sl] = aj.T @ aj
        a = (cols * sqrt_w[None, :, None]).reshape(-1, n_cols)
        r = (sub.residual * sqrt_w[None, :]).reshape(-1)
        gram[b] = _gram(a)
        cross[b] = a.T @ r
        energy[b] = r @ r
    return Design(
        candidates=list(candidates),
        slices=slices,
        gram=gram,
        cross=cross,
        energy=energy,
        weights=weights,
        gram_joints=gram_joints,
        fixed=_fixed_values(candidates),
        block_of_sample=block,
        train_blocks=train,
        test_blocks=test,
        n_samples=counts,
    )
