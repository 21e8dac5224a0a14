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


class _ApiAndPackage:
    """An API function that also answers for its same-named subpackage's attributes.

    ``import rina_logs.replay.compare as c`` looks ``replay`` up on this package and ``compare`` on what it finds;
    without this, the function had no ``compare`` and the import failed. Calling it calls the function; its
    ``__doc__``, ``__wrapped__`` (so ``inspect.signature`` and ``help`` show the function's) and ``__module__`` are
    the function's; any other attribute is the subpackage's, imported on first use.
    """

    def __init__(self, func: Any, package: str) -> None:
        import functools

        functools.update_wrapper(self, func)
        self._package = package

    def __call__(self, *args: Any, **kwargs: Any) -> Any:
        return self.__wrapped__(*args, **kwargs)

    def __getattr__(self, name: str) -> Any:
        if name.startswith("__"):
            raise AttributeError(name)
        return getattr(importlib.import_module(self._package), name)

    def __repr__(self) -> str:
        return repr(self.__wrapped__)


def __getattr__(name: str) -> Any:
    """Return the public name ``name``, importing its module on first use."""
    module = _LAZY.get(name)
    if module is None:
        raise AttributeError(f"module 'rina_logs' has no attribute {name!r}")
    value = getattr(importlib.import_module(module), name)
    if name in _SHADOWED:
        value = _ApiAndPackage(value, f"{__name__}.{name}")
    globals()[name] = value  # later look-ups skip __getattr__
    return value


def __dir__() -> list[str]:
    """Return the module's names, the lazy ones included."""
    return sorted({*globals(), *_LAZY})
