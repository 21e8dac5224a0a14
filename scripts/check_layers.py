"""Check the architecture contract (import-linter, ``[tool.importlinter]`` in pyproject.toml) on the source tree.

importers/ and replay/ install as ``rina_logs.importers`` / ``rina_logs.replay`` through setuptools'
``package-dir``, which grimp (import-linter's graph builder) cannot follow: it walks the package folder it
finds on ``sys.path``. So this script first lays out a real tree of the installed names under a temporary
folder (``rina_logs/`` with ``importers/`` and ``replay/`` copied into it; only ``*.py`` files), puts that
folder first on ``sys.path`` and runs import-linter there. Besides import-linter's contracts it checks that
every module of the package belongs to a layer of the ``flow`` contract, so that a new module cannot slip
past the layers unlisted.

    python scripts/check_layers.py              # the repository this script lives in
    python scripts/check_layers.py --root DIR   # another checkout (the architecture tests use a broken copy)

Exit status: 0 when every contract is kept and every module has a layer, 1 otherwise, 2 on a usage error.
"""

from __future__ import annotations

import argparse
import os
import shutil
import sys
import tempfile
import tomllib
from pathlib import Path

PACKAGE = "rina_logs"
# installed name -> folder of the checkout (pyproject's [tool.setuptools] package-dir)
MAPPED = {"importers": "importers", "replay": "replay"}
FLOW_CONTRACT = "flow"


def materialise(root: Path, dest: Path) -> Path:
    """Return the folder holding a real ``rina_logs`` package tree copied from the checkout ``root``."""
    ignore = shutil.ignore_patterns("__pycache__", "*.pyc")
    pkg = dest / PACKAGE
    shutil.copytree(root / PACKAGE, pkg, ignore=ignore)
    for name, folder in MAPPED.items():
        if (pkg / name).exists():
            raise SystemExit(f"error: {root / PACKAGE / name}: clashes with the mapped folder {folder}/")
        shutil.copytree(root / folder, pkg / name, ignore=ignore)
    return dest


def _layer_modules(layer: str) -> list[str]:
    """Return the module names of one entry of a layers contract (siblings split by '|' or ':')."""
    return [m.strip() for part in layer.split("|") for m in part.split(":") if m.strip()]


def uncovered(modules: set[str], layers: list[str]) -> list[str]:
    """Return the modules that no layer names (itself or an ancestor), package folders above layers excepted."""
    named = {m for layer in layers for m in _layer_modules(layer)}
    out = []
    for module in sorted(modules):
        parts = module.split(".")
        if any(".".join(parts[:i]) in named for i in range(1, len(parts) + 1)):
            continue
        if any(n.startswith(module + ".") for n in named):  # a package whose children are layered (rina_logs.robots)
            continue
        out.append(module)
    return out


def main(argv: list[str] | None = None) -> int:
    """Run the contracts on the tree; return the exit status."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--root", type=Path, default=Path(__file__).resolve().parents[1], help="checkout to check")
    args = parser.parse_args(argv)
    root: Path = args.root.resolve()
    config = root / "pyproject.toml"
    if not config.is_file():
        print(f"error: {config}: no such file", file=sys.stderr)
        return 2
    contracts = tomllib.loads(config.read_text())["tool"]["importlinter"]["contracts"]
    flow = next(c for c in contracts if c.get("id") == FLOW_CONTRACT)

    from importlinter.cli import lint_imports

    with tempfile.TemporaryDirectory(prefix="rina-logs-layers-") as tmp:
        tree = materialise(root, Path(tmp))
        sys.path.insert(0, str(tree))
        cwd = Path.cwd()
        os.chdir(tree)  # import-linter puts the working folder first on sys.path: the copy must be what it finds
        for name in [m for m in sys.modules if m == PACKAGE or m.startswith(PACKAGE + ".")]:
            del sys.modules[name]  # grimp finds the package through importlib: the copy, not an installed one
        try:
            import grimp

            graph = grimp.build_graph(PACKAGE, cache_dir=None)
            missing = uncovered(set(graph.modules), list(flow["layers"]))
            status = lint_imports(config_filename=str(config), no_cache=True, no_logo=True)
        finally:
            os.chdir(cwd)
            sys.path.remove(str(tree))
    if missing:
        print(f"error: {config}: module(s) in no layer of contract {FLOW_CONTRACT!r}: {', '.join(missing)}")
    return 1 if status or missing else 0


if __name__ == "__main__":
    sys.exit(main())
