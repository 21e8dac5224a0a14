"""Compensators in the twin's loop (the motors get a_ex - ŷ) and the registry that names them for the CLI.

A spec on the command line is ``NAME`` or ``NAME:ARG`` (e.g. ``rina:model.safetensors``, ``physics:params.json``).
Other parts of rina-logs register their factories here with :func:`register_compensator`; ``none`` is built in.
Modules that register themselves are listed in ``PROVIDERS`` and imported on first lookup, so a registry query
sees every compensator that is installed.
"""

from __future__ import annotations

import importlib
import importlib.util
from collections.abc import Callable
from typing import TYPE_CHECKING, Protocol, runtime_checkable

import numpy as np

from rina_logs.errors import ConfigError

if TYPE_CHECKING:
    from rina_logs.replay.twin.controller import ControllerObs


@runtime_checkable
class Compensator(Protocol):
    """Predicts the residual ŷ_t (12,) from the state, the nominal command a_ex and the last measured residual."""

    name: str

    def reset(self) -> None:
        """Forget all adaptation state (called once before a run)."""

    def update(self, obs: ControllerObs, a_ex: np.ndarray, y_prev: np.ndarray | None) -> np.ndarray:
        """Return ŷ_t (12,); ``y_prev`` = a_act(t-1) - a_ex(t-1) from the nominal model, None if unavailable."""
        ...


class NoCompensation:
    """The uncompensated controller: ŷ = 0."""

    name = "none"

    def reset(self) -> None:
        """Nothing to forget."""

    def update(self, obs: ControllerObs, a_ex: np.ndarray, y_prev: np.ndarray | None) -> np.ndarray:
        """Return zeros."""
        return np.zeros_like(a_ex)


CompensatorFactory = Callable[[str | None], Compensator]
COMPENSATORS: dict[str, CompensatorFactory] = {"none": lambda arg: NoCompensation()}
# Modules that call register_compensator when imported (missing ones are skipped).
PROVIDERS: tuple[str, ...] = (
    "rina_logs.replay.compensators",
    "rina_logs.diagnose.compensator",
)
_loaded = False


def register_compensator(name: str, factory: CompensatorFactory) -> None:
    """Make ``name`` (the part before ':' of a spec) build compensators with ``factory(arg)``."""
    if not name or ":" in name:
        raise ConfigError(f"compensator name {name!r} must be non-empty and contain no ':'")
    COMPENSATORS[name] = factory


def _load_providers() -> None:
    global _loaded
    if _loaded:
        return
    _loaded = True
    for mod in PROVIDERS:
        try:
            found = importlib.util.find_spec(mod) is not None
        except ModuleNotFoundError:
            found = False
        if found:
            importlib.import_module(mod)


def known_compensators() -> list[str]:
    """Return the registered compensator names."""
    _load_providers()
    return sorted(COMPENSATORS)


def make_compensator(spec: str | None) -> Compensator | None:
    """Return the compensator named by ``spec`` (``NAME`` or ``NAME:ARG``), None for no spec or ``none``."""
    if spec is None or spec == "none":
        return None
    _load_providers()
    name, sep, arg = spec.partition(":")
    if name not in COMPENSATORS:
        raise ConfigError(f"unknown compensator {name!r}; known: {', '.join(sorted(COMPENSATORS))}")
    return COMPENSATORS[name](arg if sep else None)
