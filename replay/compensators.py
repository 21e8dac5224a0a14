"""Registers the replay compensators with the twin: ``rina:``, ``rina-kalman:``, ``rina-eq5:``, ``mlp:MODEL``.

``rina`` and ``rina-kalman`` learn the residual left after the command actually sent (``residual="command"``);
``rina-eq5`` is Algorithm 2 with the paper's literal residual y = a_act − a_ex (Eq. 5, ``residual="nominal"``),
which in the loop settles near half the payload torque, with ŷ subtracted from the motors' command; it is kept for
comparison. The others hand the stance legs' share of ŷ to the go1 twin's controller as a known trunk wrench (the MPC
and the whole-body step hold it, on whichever feet are in stance) instead of a torque added after the controller;
swing legs still get the torque (``feed``, replay.twin.compensator; ``compare --feed torque`` sends it all as torque).

``FACTORIES`` maps each kind to ``factory(MODEL_FOLDER)``: the caller passes them to the twin
(``make_compensator(spec, FACTORIES)``; ``rina_logs.plugins`` gathers every part's). The adaptation uses
``CLOSED_LOOP_ADAPTATION`` (the loop's defaults, models.adaptation); ``rina-logs compare`` passes its own options.
"""

from __future__ import annotations

from functools import lru_cache, partial
from pathlib import Path

from rina_logs.errors import ConfigError
from rina_logs.models.adaptation import CLOSED_LOOP_ADAPTATION, AdaptationConfig
from rina_logs.replay.closed_loop import MlpCompensator, RinaCompensator
from rina_logs.replay.open_loop import ResidualModel
from rina_logs.replay.twin.compensator import Compensator, CompensatorFactory

KINDS: tuple[str, ...] = ("rina", "rina-kalman", "rina-eq5", "mlp")


@lru_cache(maxsize=16)
def _load(path: str) -> ResidualModel:
    from rina_logs.models import load_model

    model: ResidualModel = load_model(path)
    return model


def build_compensator(kind: str, model_path: str | None, config: AdaptationConfig | None = None,
                      *, init_from_training: bool = False) -> Compensator:  # fmt: skip
    """Return a fresh compensator of ``kind`` for the model folder ``model_path``."""
    if kind not in KINDS:
        raise ConfigError(f"unknown replay compensator {kind!r}; known: {', '.join(KINDS)}")
    if not model_path:
        raise ConfigError(f"compensator {kind!r} needs a model: '{kind}:MODEL_FOLDER'")
    model = _load(str(Path(model_path)))
    name = f"{kind}:{Path(model_path).name}"
    if kind == "mlp":
        if model.kind != "mlp":
            raise ConfigError(f"compensator 'mlp' needs an mlp model; {model_path} is {model.kind!r}")
        return MlpCompensator(model, name)
    if model.kind != "rina":
        raise ConfigError(f"compensator {kind!r} needs a rina model; {model_path} is {model.kind!r}")
    law = "kalman" if kind == "rina-kalman" else "ls"
    cfg = config or CLOSED_LOOP_ADAPTATION
    if cfg.law != law:
        cfg = AdaptationConfig(**{**cfg.__dict__, "law": law})
    comp = RinaCompensator(
        model, name, cfg, init_from_training=init_from_training, residual="nominal" if kind == "rina-eq5" else "command"
    )
    if kind == "rina-eq5":  # the paper as written: Eq. 5's residual and ŷ subtracted from the command (Eq. 1)
        comp.feed = "torque"
    if kind == "rina-kalman":
        # The Kalman law's M carries seconds of history, a mix of both diagonals' stance loads; on the swing legs that
        # ŷ rocked the trunk (7.5 lb FL, 20 s, seed 0: three-axis angular 0.359 rad/s with it, 0.268 without; WBIC
        # 0.284; linear 0.112 / 0.106). The least-squares law re-fits every 10 ms and gains from it (0.096 / 0.108).
        comp.feed_swing_torque = False
    return comp


def stale_twin_models(specs: list[str], twin: str | None = None) -> list[str]:
    """Return one warning per model in ``specs`` that was trained on data recorded by another twin than this one.

    ``twin``: the preset of the loop the models go into (default: the default preset); a model trained on another
    preset's data (``legacy`` against ``go1``) or on older twin code is flagged. Models trained on field logs (no
    recorded twin version) are never flagged.
    """
    from rina_logs.replay.twin.presets import DEFAULT_PRESET
    from rina_logs.replay.twin.twinlog import twin_version

    preset = DEFAULT_PRESET if twin is None else twin
    current = twin_version(preset)
    out: list[str] = []
    for spec in specs:
        kind, _, path = spec.partition(":")
        if kind not in KINDS or not path:
            continue
        versions = getattr(_load(str(Path(path))), "config", {}).get("twin_versions") or []
        if versions and current not in versions:
            out.append(f"{path}: trained on twin data recorded by twin {', '.join(versions)}, but this twin is "
                       f"{current} ({preset!r} preset; controller, probe, plant or preset changed); re-record "
                       "and retrain for numbers that hold")  # fmt: skip
    return out


def _build(kind: str, arg: str | None) -> Compensator:
    """Return ``build_compensator(kind, arg)`` (module-level, so that a factory pickles to a worker)."""
    return build_compensator(kind, arg)


FACTORIES: dict[str, CompensatorFactory] = {kind: partial(_build, kind) for kind in KINDS}
