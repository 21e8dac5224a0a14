"""Return the parts that the twin and compare take from their caller: every compensator factory installed.

The twin (``replay.twin``) sits below the models and the diagnosis, so it names no compensator module; the
CLI and the Python API build this registry and pass it in. Besides rina-logs' own (``rina``, ``rina-kalman``,
``rina-eq5``, ``mlp`` from ``replay.compensators``; ``physics`` from ``diagnose.compensator``),
an installed distribution may add compensators under the entry-point group ``rina_logs.compensators``: each
entry names a callable ``factory(arg: str | None) -> Compensator``, loaded when a spec first names it.
"""

from __future__ import annotations

import importlib.metadata
from functools import partial
from typing import TYPE_CHECKING

from rina_logs.errors import ConfigError

if TYPE_CHECKING:
    from rina_logs.replay.twin.compensator import Compensator, CompensatorFactory

ENTRY_POINT_GROUP = "rina_logs.compensators"


def _from_entry_point(entry: importlib.metadata.EntryPoint, arg: str | None) -> Compensator:
    """Return the compensator the entry point's factory builds for ``arg`` (loading the plugin now)."""
    try:
        factory = entry.load()
    except Exception as err:  # a broken plugin is one error naming it, not a traceback from its import
        raise ConfigError(f"compensator plugin {entry.name!r} ({entry.value}) does not load: {err}") from err
    if not callable(factory):
        raise ConfigError(f"compensator plugin {entry.name!r} ({entry.value}) is not callable")
    compensator: Compensator = factory(arg)
    return compensator


def compensator_factories() -> dict[str, CompensatorFactory]:
    """Return name -> factory for every compensator besides the twin's built-in ``none``.

    rina-logs' own names win over a plugin's of the same name (the plugin is then not offered).
    """
    from rina_logs.diagnose.compensator import FACTORIES as PHYSICS
    from rina_logs.replay.compensators import FACTORIES as LEARNED

    out: dict[str, CompensatorFactory] = {**LEARNED, **PHYSICS}
    for entry in importlib.metadata.entry_points(group=ENTRY_POINT_GROUP):
        if entry.name not in out and entry.name != "none":
            out[entry.name] = partial(_from_entry_point, entry)
    return out
