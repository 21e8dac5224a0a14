"""Compensators in the twin's loop (the motors get a_ex - ŷ), and how a spec names one.

A spec is ``NAME`` or ``NAME:ARG`` (e.g. ``rina:MODEL_FOLDER``, ``physics:params.json``). Only ``none`` is built
in: the caller passes the other factories in (``factories``, name -> ``factory(arg)``), as the mcap reader takes
its decoder factories from its caller. The twin sits below the models and the diagnosis that provide
compensators, so it never imports them; ``rina_logs.plugins.compensator_factories()`` gathers them for the CLI
and the Python API.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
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


# How a compensator's ŷ reaches the robot (its ``feed`` attribute; none means "torque"):
# - "torque": the motors get a_ex − ŷ, a torque added after the controller;
# - "mpc": the stance legs' share of ŷ becomes a known wrench on the trunk that the controller's MPC and whole-body
#   step hold (``WBICController.stance_wrench``), so the force plan puts it on whichever feet are in stance; the
#   swing legs still get the torque. The wrench is low-passed over ``feed_smoothing_s`` and keeps the axes
#   ``feed_wrench_axes`` (world force x, y, z, moment x, y, z; None: all six).
FEEDS: tuple[str, ...] = ("torque", "mpc")
# 0.3 s (about half a trot cycle of two stance phases): a payload's wrench is the same whichever diagonal carries it,
# while the stance legs' ŷ jumps at each switch; 0.1 s let those jumps through (7.5 lb FL, 20 s: angular −1 %
# against WBIC), 0.3 s +6.5 %, 1 s about the same (README, issue 16)
WRENCH_SMOOTHING_S = 0.3
# The support wrench: vertical force, roll and pitch moments. A load on the trunk acts in these; the stance feet's
# normal-force sensors measure them, while the horizontal force and yaw moment mapped from the legs' residual torque
# carry the unsensed tangential foot forces (all six axes: 7.5 lb FL linear +14 %, these three +21 %).
SUPPORT_AXES: tuple[float, ...] = (0.0, 0.0, 1.0, 1.0, 1.0, 0.0)


class WrenchFeed:
    """Mixin of a compensator whose stance legs' ŷ reaches the controller as a trunk wrench (the "mpc" feed)."""

    feed: str = "mpc"
    feed_smoothing_s: float = WRENCH_SMOOTHING_S
    feed_wrench_axes: tuple[float, ...] | None = SUPPORT_AXES
    # whether the swing legs get their ŷ as torque (feed "mpc"); False: only the stance legs' wrench reaches the robot
    feed_swing_torque: bool = True


class NoCompensation:
    """The uncompensated controller: ŷ = 0."""

    name = "none"

    def reset(self) -> None:
        """Nothing to forget."""

    def update(self, obs: ControllerObs, a_ex: np.ndarray, y_prev: np.ndarray | None) -> np.ndarray:
        """Return zeros."""
        return np.zeros_like(a_ex)


CompensatorFactory = Callable[[str | None], Compensator]
Factories = Mapping[str, CompensatorFactory]


def _no_compensation(arg: str | None) -> Compensator:
    """Return the uncompensated controller's compensator (module-level: it pickles to a worker)."""
    return NoCompensation()


BUILTIN: Factories = {"none": _no_compensation}


def _all(factories: Factories | None) -> dict[str, CompensatorFactory]:
    """Return the built-in factories and ``factories`` (which may not redefine a built-in), names checked."""
    extra = dict(factories or {})
    for name in extra:
        if not name or ":" in name:
            raise ConfigError(f"compensator name {name!r} must be non-empty and contain no ':'")
        if name in BUILTIN:
            raise ConfigError(f"compensator name {name!r} is built in")
    return {**BUILTIN, **extra}


def known_compensators(factories: Factories | None = None) -> list[str]:
    """Return the compensator names: the built-in ones and those of ``factories``."""
    return sorted(_all(factories))


def make_compensator(spec: str | None, factories: Factories | None = None) -> Compensator | None:
    """Return the compensator named by ``spec`` (``NAME`` or ``NAME:ARG``), None for no spec or ``none``.

    ``factories`` (name -> ``factory(arg)``) are the compensators besides the built-in ``none``.
    """
    known = _all(factories)  # a bad registry is an error whatever the spec
    if spec is None or spec == "none":
        return None
    name, sep, arg = spec.partition(":")
    if name not in known:
        raise ConfigError(f"unknown compensator {name!r}; known: {', '.join(sorted(known))}")
    return known[name](arg if sep else None)
