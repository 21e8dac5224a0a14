"""rina-logs: quadruped field logs to residual dynamics, RINA compensation and diagnosis.

The Python API, one call per stage (each imported on first use, so ``import rina_logs`` stays fast)::

    import rina_logs as rl
    run = rl.estimate(rl.import_log("walk.mcap"))

See README.md, section "From Python".
"""

from __future__ import annotations

import importlib
import sys
import types
from typing import TYPE_CHECKING, Any

from rina_logs._version import __version__

__all__ = [
    "RinaLogsError",
    "RinaLogsWarning",
    "Run",
    "__version__",
    "build_dataset",
    "compare",
    "diagnose",
    "estimate",
    "import_log",
    "import_logs",
    "load_model",
    "read_run",
    "replay",
    "train",
    "view",
    "write_run",
]

# public name -> module that defines it; resolved by __getattr__ (PEP 562) on first access
_LAZY: dict[str, str] = {
    "Run": "rina_logs.run",
    "read_run": "rina_logs.run",
    "write_run": "rina_logs.run",
    "RinaLogsError": "rina_logs.errors",
    "RinaLogsWarning": "rina_logs.errors",
    "import_log": "rina_logs._api",
    "import_logs": "rina_logs._api",
    "estimate": "rina_logs._api",
    "build_dataset": "rina_logs._api",
    "train": "rina_logs._api",
    "load_model": "rina_logs._api",
    "replay": "rina_logs._api",
    "compare": "rina_logs._api",
    "diagnose": "rina_logs._api",
    "view": "rina_logs._api",
}

if TYPE_CHECKING:
    from rina_logs._api import (
        build_dataset,
        compare,
        diagnose,
        estimate,
        import_log,
        import_logs,
        load_model,
        replay,
        train,
        view,
    )
    from rina_logs.errors import RinaLogsError, RinaLogsWarning
    from rina_logs.run import Run, read_run, write_run


# API functions named like a subpackage (rina_logs.replay, rina_logs.diagnose): importing the subpackage would
# otherwise rebind the package attribute to the module, and ``rl.replay(...)`` would stop working
_SHADOWED = frozenset({"replay", "diagnose"})


class _Package(types.ModuleType):
    """The ``rina_logs`` module object: keeps its API functions when a same-named subpackage is imported."""

    def __setattr__(self, name: str, value: Any) -> None:
        if name in _SHADOWED and isinstance(value, types.ModuleType):
            return  # the subpackage stays reachable through ``import`` (sys.modules); the name stays the function
        super().__setattr__(name, value)


sys.modules[__name__].__class__ = _Package


def __getattr__(name: str) -> Any:
    """Return the public name ``name``, importing its module on first use."""
    module = _LAZY.get(name)
    if module is None:
        raise AttributeError(f"module 'rina_logs' has no attribute {name!r}")
    value = getattr(importlib.import_module(module), name)
    globals()[name] = value  # later look-ups skip __getattr__
    return value


def __dir__() -> list[str]:
    """Return the module's names, the lazy ones included."""
    return sorted({*globals(), *_LAZY})
