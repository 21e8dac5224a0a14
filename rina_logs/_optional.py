"""Optional extras: which package each extra brings, and the one error a missing one gives.

The base install imports, estimates, computes dynamics, builds datasets and diagnoses. Training and trained
models (``[train]``: torch, safetensors), the MuJoCo twin (``[twin]``) and the rerun viewer (``[view]``) are
extras; ``[all]`` is all three. Every module that imports one of those packages does it inside
:func:`requires_extra`, so a user who reaches it without the extra reads one line naming the extra and the pip
command, not a traceback from deep inside the import chain.
"""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager

from rina_logs.errors import MissingExtra

# extra -> (who needs it, top-level modules it provides). One table: pyproject.toml's extras list the same
# distributions (tests/core/test_extras.py checks the two agree).
EXTRAS: dict[str, tuple[str, tuple[str, ...]]] = {
    "train": ("training and trained models need", ("torch", "safetensors")),
    "twin": ("the twin needs", ("mujoco", "quadprog")),
    "view": ("the viewer needs", ("rerun", "mujoco")),
}
# import name -> the distribution pip installs it from, where they differ
DISTRIBUTION = {"rerun": "rerun-sdk"}


def missing_extra(module: str, extra: str) -> MissingExtra:
    """Return the error for ``module`` (a top-level import name) missing from extra ``extra``."""
    who, _ = EXTRAS[extra]
    dist = DISTRIBUTION.get(module, module)
    return MissingExtra(f"{who} {dist}: pip install 'rina-logs[{extra}]'")


@contextmanager
def requires_extra(extra: str) -> Iterator[None]:
    """Return a context in which a missing package of extra ``extra`` raises :class:`MissingExtra`.

    Only the extra's own packages are translated: a module missing for another reason (a broken install of
    a dependency of theirs) keeps its own ``ModuleNotFoundError``.
    """
    _, modules = EXTRAS[extra]
    try:
        yield
    except ModuleNotFoundError as err:
        top = (err.name or "").partition(".")[0]
        if top in modules:
            raise missing_extra(top, extra) from None
        raise
