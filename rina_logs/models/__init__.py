"""Learned residual models: RINA basis network Psi, discriminator zeta, MLP baseline.

Stable API for other stages: ``load_model(path) -> TrainedModel`` (see :mod:`rina_logs.models.checkpoint`)
and ``build_features(run, spec)`` (see :mod:`rina_logs.features`). Imported lazily so that feature
code does not pull in torch.
"""

from __future__ import annotations

import importlib
from typing import Any

_LAZY = {
    "load_model": "rina_logs.models.checkpoint",
    "TrainedModel": "rina_logs.models.checkpoint",
    "save_model": "rina_logs.models.checkpoint",
    "build_features": "rina_logs.features",
    "FEATURES": "rina_logs.features",
    "TrainConfig": "rina_logs.models.train",
}

__all__ = sorted(_LAZY)


def __getattr__(name: str) -> Any:
    """Return the lazily imported public name ``name``."""
    if name in _LAZY:
        return getattr(importlib.import_module(_LAZY[name]), name)
    raise AttributeError(f"module 'rina_logs.models' has no attribute {name!r}")
