"""Open-loop replay over historical residual Runs: what each compensator would have predicted.

Every method sees the log causally: RINA's M at step t is solved only from samples before t
(Algorithm 2, vectorised in ``adaptation_batch``), the MLP predicts from x_t alone, and the
zero compensator predicts nothing. Outputs per method: ŷ (``yhat_*``) and a_rina = a_ex − ŷ
(``a_rina_*``) as a new Run, and the residual metrics.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Protocol, cast

import numpy as np

from rina_logs.errors import ConfigError, MissingField
from rina_logs.models.adaptation import AdaptationConfig, FloatArray
from rina_logs.models.adaptation_batch import adapt_batch
from rina_logs.replay.metrics import residual_metrics
from rina_logs.run import JSONValue, Run, RunMeta, StageInfo

METHOD_KINDS: tuple[str, ...] = ("zero", "mlp", "rina", "rina-kalman")


class ResidualModel(Protocol):
    """What the replays need of a trained model (``rina_logs.models.TrainedModel``)."""

    kind: str
    features: str
    feature_names: list[str]
    mixing: dict[str, FloatArray]
    path: Path | None

    def check_compatible(self, other: Run | RunMeta) -> None: ...
    def basis(self, x_raw: FloatArray) -> FloatArray: ...
    def predict(self, x_raw: FloatArray) -> FloatArray: ...
    def basis_one(self, x: FloatArray) -> FloatArray: ...
    def predict_one(self, x: FloatArray) -> FloatArray: ...


@dataclass(frozen=True)
class Method:
    """One compensator to replay: a kind, the model it uses and the adaptation law."""

    kind: str
    model: ResidualModel | None = None
    model_name: str = ""
    config: AdaptationConfig | None = None
    init_from_training: bool = False  # start M at the model's all-training fit instead of ∅

    def __post_init__(self) -> None:
        if self.kind not in METHOD_KINDS:
            raise ConfigError(f"unknown method {self.kind!r}; known: {', '.join(METHOD_KINDS)}")
        if self.kind != "zero" and self.model is None:
            raise ConfigError(f"method {self.kind!r} needs a model")
        if self.model is not None:
            need = "mlp" if self.kind == "mlp" else "rina"
            if self.kind != "zero" and self.model.kind != need:
                raise ConfigError(f"method {self.kind!r} needs a {need!r} model; {self.model_name!r} is "
                                  f"{self.model.kind!r}")  # fmt: skip

    @property
    def name(self) -> str:
        """Return the method's label (``rina:MODEL``, ``mlp:MODEL``, ``zero``)."""
        return self.kind if self.kind == "zero" else f"{self.kind}:{self.model_name}"

    def adaptation(self) -> AdaptationConfig:
        """Return the adaptation law this method runs (the Kalman law for ``rina-kalman``)."""
        cfg = self.config or AdaptationConfig()
        law = "kalman" if self.kind == "rina-kalman" else "ls"
        if cfg.law == law:
            return cfg
        return AdaptationConfig(**{**cfg.__dict__, "law": law})


def methods_for(
    models: Sequence[tuple[str, ResidualModel]],
    config: AdaptationConfig,
    laws: Sequence[str] = ("ls",),
    *,
    include_zero: bool = True,
    init_from_training: bool = False,
) -> list[Method]:
    """Return the methods to replay: zero, each MLP model, and each RINA model under each law."""
    out = [Method("zero")] if include_zero else []
    for name, model in models:
        if model.kind == "mlp":
            out.append(Method("mlp", model, name))
            continue
        for law in laws:
            kind = "rina" if law == "ls" else "rina-kalman"
            out.append(Method(kind, model, name, config, init_from_training))
    return out


@dataclass
class OpenLoopResult:
    """ŷ of one method over one Run, with its metrics and how long it took."""

    method: Method
    yhat: FloatArray
    metrics: dict[str, JSONValue]
    params: dict[str, JSONValue]
    seconds: float


def residual_arrays(run: Run) -> tuple[FloatArray, FloatArray]:
    """Return (y, a_ex) of a residual Run; a Run without them is a MissingField naming the group."""
    for prefix, what in (("res", "residual y (run `rina-logs estimate` first)"), ("tau_cmd", "a_ex")):
        if not run.has(prefix):
            raise MissingField(f"open-loop replay needs the {what}: no '{prefix}_*' columns", path=run.path)
    y = run.array("res")
    bad = np.flatnonzero(~np.isfinite(y).all(axis=1))
    if bad.size:
        raise MissingField(f"residual 'res_*' is not finite at row {int(bad[0])} ({bad.size} rows)", path=run.path)
    return y, run.array("tau_cmd")


def replay_method(run: Run, method: Method, y: FloatArray, features: dict[str, FloatArray]) -> OpenLoopResult:
    """Return ŷ of ``method`` over ``run`` (features cached per spec in ``features``)."""
    from rina_logs.models import build_features  # lazy: keeps torch-free imports light

    start = time.perf_counter()
    params: dict[str, JSONValue] = {"method": method.name}
    if method.kind == "zero":
        yhat = np.zeros_like(y)
    else:
        model = method.model
        assert model is not None  # guaranteed by Method.__post_init__
        model.check_compatible(run)
        if model.features not in features:
            features[model.features] = build_features(run, model.features)
        X = features[model.features]
        params["model"] = str(model.path) if model.path is not None else method.model_name
        params["features"] = model.features
        if method.kind == "mlp":
            yhat = model.predict(X)
        else:
            cfg = method.adaptation()
            m0 = model.mixing.get("M_all") if method.init_from_training else None
            if method.init_from_training and m0 is None:
                raise ConfigError(f"model {method.model_name!r} stores no training fit 'M_all' to start M from")
            res = adapt_batch(model.basis(X), y, cfg, m0)
            yhat = res.yhat
            params["adaptation"] = cast("JSONValue", dict(res.method))
            params["adaptation_updates"] = res.n_updates
            params["adaptation_clipped"] = res.n_clipped
            params["initial_M"] = "training fit M_all" if m0 is not None else "none (M = ∅ until the first update)"
    seconds = time.perf_counter() - start
    metrics = residual_metrics(y, yhat, run.joints)
    return OpenLoopResult(method, yhat, metrics, params, seconds)


def replay_run(run: Run, methods: Sequence[Method]) -> list[OpenLoopResult]:
    """Return the open-loop replay of every method over one residual Run."""
    y, _ = residual_arrays(run)
    features: dict[str, FloatArray] = {}
    return [replay_method(run, m, y, features) for m in methods]


def compensated_run(run: Run, result: OpenLoopResult) -> Run:
    """Return ``run`` plus ŷ (``yhat_*``) and a_rina = a_ex − ŷ (``a_rina_*``), with the replay stage recorded."""
    a_ex = run.array("tau_cmd")
    stage = StageInfo("replay", params=dict(result.params))
    out = run.with_group("yhat", result.yhat)
    return out.with_group("a_rina", a_ex - result.yhat, stage=stage)
