"""Residual-prediction evaluation: zero compensation, MLP, RINA adapted on a window, RINA on the go, RINA oracle.

Per Run of each condition the first ``adapt_s`` seconds of its rows are the adaptation window; every method
is scored on the later rows only. RINA fits M once on the window (ridge ρ and Frobenius clip γ of the model,
in its normalised units); ``rina-online`` / ``rina-kalman`` run Algorithm 2 causally over the whole Run (the
replay engine's one implementation, default law settings: M at a row uses only earlier rows, so no scored
sample is ever fitted on) and are scored on the same later rows; the oracle fits M on the scored rows
themselves (hindsight floor, no clip).
Conditions are in-distribution (ID) for a model when it was trained on them, out-of-distribution (OOD)
otherwise. On a model's own training dataset, ID conditions are scored on the validation split only.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import pandas as pd

from rina_logs.datasets import Dataset
from rina_logs.errors import ConfigError
from rina_logs.models.adaptation import AdaptationConfig
from rina_logs.models.adaptation_batch import adapt_batch
from rina_logs.models.checkpoint import TrainedModel
from rina_logs.run import FloatArray


def fit_mixing(z: FloatArray, y: FloatArray, ridge: float, gamma: float | None, y_scale: FloatArray) -> FloatArray:
    """Return M (k, 12) = ridge least squares of y on z, clipped to ‖M/σ_y‖_F ≤ γ (normalised units)."""
    m = np.linalg.solve(z.T @ z + ridge * np.eye(z.shape[1]), z.T @ (y / y_scale))
    norm = float(np.linalg.norm(m))
    if gamma is not None and norm > gamma:
        m *= gamma / norm
    return np.asarray(m * y_scale)


@dataclass
class Method:
    """One row of predictions to score: a name, a kind and the model behind it (None for zero)."""

    name: str
    kind: str  # zero | mlp | rina | rina-online | rina-kalman | oracle
    model: TrainedModel | None = None


def method_list(models: Sequence[TrainedModel]) -> list[Method]:
    """Return the methods to compare: zero, then per model its MLP output or RINA adapted + oracle."""
    out = [Method("zero", "zero")]
    seen: set[str] = set()
    for i, model in enumerate(models):
        base = model.path.name if model.path is not None else f"model{i}"
        name = base if base not in seen else f"{base}#{i}"
        seen.add(name)
        if model.kind == "mlp":
            out.append(Method(f"mlp:{name}", "mlp", model))
        else:
            out += [Method(f"{kind}:{name}", kind, model) for kind in ("rina", "rina-online", "rina-kalman", "oracle")]
    return out


def _predict(method: Method, x: FloatArray, y: FloatArray, adapt: np.ndarray, score: np.ndarray) -> FloatArray:
    if method.model is None:
        return np.zeros_like(y[score])
    model = method.model
    if method.kind == "mlp":
        return model.predict(x[score])
    if method.kind in ("rina-online", "rina-kalman"):
        rows_run = np.sort(np.concatenate([adapt, score]))
        law = "kalman" if method.kind == "rina-kalman" else "ls"
        yhat = adapt_batch(model.basis(x[rows_run]), y[rows_run], AdaptationConfig(law=law)).yhat
        out_online: FloatArray = yhat[np.searchsorted(rows_run, score)]
        return out_online
    z = model.basis(x)
    y_scale = model.y_scale
    rows = adapt if method.kind == "rina" else score
    gamma = model.gamma if method.kind == "rina" else None
    out: FloatArray = z[score] @ fit_mixing(z[rows], y[rows], model.ridge, gamma, y_scale)
    return out


def evaluate(models: Sequence[TrainedModel], ds: Dataset, *, adapt_s: float = 1.0) -> pd.DataFrame:
    """Return per (condition, method, joint) RMSE rows (plus joint 'all'), with group ID/OOD and sample counts."""
    if not models:
        raise ConfigError("give at least one model to evaluate")
    if not adapt_s > 0:
        raise ConfigError(f"adapt_s must be > 0, got {adapt_s}")
    for model in models:
        model.check_compatible(ds)
    methods = method_list(models)
    joints = ds.meta.joints
    records: list[dict[str, object]] = []
    for ci, label in enumerate(ds.meta.conditions):
        trained_on = [label in m.conditions for m in models]
        group = "ID" if all(trained_on) else ("OOD" if not any(trained_on) else "mixed")
        own = any(m.dataset_hash == ds.meta.dataset_hash for m in models)
        split = "val" if own and any(trained_on) else "all"
        rows = ds.rows(split)
        rows = rows[rows["condition"] == ci]
        x = rows[ds.x_columns].to_numpy(np.float64)
        y = rows[ds.y_columns].to_numpy(np.float64)
        t = rows["t"].to_numpy(np.float64)
        run = rows["run"].to_numpy()
        first = pd.Series(t).groupby(run).transform("min").to_numpy()
        adapt = t < first + adapt_s
        score = ~adapt
        if adapt.sum() < 2 or score.sum() < 1:
            raise ConfigError(
                f"condition {label!r} ({split} split) has {int(adapt.sum())} adaptation and "
                f"{int(score.sum())} scored samples: use longer Runs or a shorter adaptation window",
                parameter="adapt_s",
            )
        per_run = [(np.flatnonzero(adapt & (run == r)), np.flatnonzero(score & (run == r))) for r in np.unique(run)]
        for method in methods:
            err = np.vstack(
                [
                    y[s_idx] - _predict(method, x, y, a_idx, s_idx)
                    for a_idx, s_idx in per_run
                    if len(a_idx) >= 2 and len(s_idx)
                ]
            )
            rmse = np.sqrt((err**2).mean(axis=0))
            base = {
                "condition": label,
                "group": group,
                "split": split,
                "method": method.name,
                "kind": method.kind,
                "n_adapt": int(adapt.sum()),
                "n_scored": int(score.sum()),
            }
            records += [{**base, "joint": j, "rmse": float(v)} for j, v in zip(joints, rmse, strict=True)]
            records.append({**base, "joint": "all", "rmse": float(np.sqrt((err**2).mean()))})
    return pd.DataFrame.from_records(records)


def summary_table(result: pd.DataFrame) -> pd.DataFrame:
    """Return one row per condition (joint 'all' RMSE per method) plus ID/OOD mean rows."""
    allj = result[result["joint"] == "all"]
    order = list(dict.fromkeys(allj["method"]))
    table = allj.pivot_table(index=["group", "condition"], columns="method", values="rmse", sort=False)[order]
    counts = allj.groupby(["group", "condition"], sort=False)["n_scored"].first()
    table.insert(0, "n_scored", counts)
    means = [table.xs(g, level="group")[order].mean().rename((g, f"{g} mean")) for g in dict.fromkeys(allj["group"])]
    out = pd.concat([table, pd.DataFrame(means)])
    out.index = pd.MultiIndex.from_tuples(out.index, names=["group", "condition"])
    return out


def to_markdown(table: pd.DataFrame, *, title: str, note: str) -> str:
    """Return the summary table as Markdown (RMSE in N·m)."""
    cols = list(table.columns)
    lines = [
        f"# {title}",
        "",
        note,
        "",
        "| group | condition | " + " | ".join(cols) + " |",
        "|" + "---|" * (len(cols) + 2),
    ]
    for (group, cond), row in table.iterrows():
        cells = [("" if pd.isna(row[c]) else str(int(row[c]))) if c == "n_scored" else f"{row[c]:.3f}" for c in cols]
        lines.append(f"| {group} | {cond} | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"
