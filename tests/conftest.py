"""Suite-wide settings: batch verbs run in process unless a test asks for workers (no cluster per CLI call).

The repository root goes first on ``sys.path`` so that the tests import their shared inputs as ``tests.fixtures``
(pytest's importlib mode adds no folder by itself).
"""

import os
import sys
from pathlib import Path

os.environ.setdefault("RINA_LOGS_JOBS", "1")
_ROOT = str(Path(__file__).resolve().parents[1])
if _ROOT not in sys.path:
    sys.path.insert(0, _ROOT)
