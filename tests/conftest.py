"""Suite-wide settings: batch verbs run in process unless a test asks for workers (no cluster per CLI call).

The repository root goes first on ``sys.path`` so that the tests import their shared inputs as ``tests.fixtures``
(pytest's importlib mode adds no folder by itself).

Test tiers (markers, see pyproject.toml): every test is ``unit``, ``integration`` or ``acceptance``; ``slow`` ones
are left out of all three runs but ``make test-slow``. A test without a tier marker takes its folder's tier
(:data:`FOLDER_TIERS`, else ``unit``). ``make test`` runs unit + integration (the default selection in
pyproject.toml); ``make test-acceptance`` runs the end-to-end cases on the shipped sample logs and the README
(CI runs both, .ci/run).
"""

import os
import sys
from pathlib import Path

import pytest

os.environ.setdefault("RINA_LOGS_JOBS", "1")
_ROOT = str(Path(__file__).resolve().parents[1])
if _ROOT not in sys.path:
    sys.path.insert(0, _ROOT)

TIERS = ("unit", "integration", "acceptance")
# folders whose tests drive the CLI, chain several stages through real files, or check the whole tree
FOLDER_TIERS = {
    "cli": "integration", "core": "integration", "execution": "integration", "notebooks": "integration",
    "architecture": "integration",
}  # fmt: skip
_TESTS = Path(__file__).resolve().parent


@pytest.hookimpl(tryfirst=True)  # before -m selects on the markers
def pytest_collection_modifyitems(items: list[pytest.Item]) -> None:
    """Give every test without a tier marker the tier of its folder."""
    for item in items:
        if any(item.get_closest_marker(t) is not None for t in TIERS):
            continue
        try:
            folder = item.path.resolve().relative_to(_TESTS).parts[0]
        except ValueError:
            folder = ""
        item.add_marker(FOLDER_TIERS.get(folder, "unit"))
