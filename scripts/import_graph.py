"""Print facts of a checkout's import graph as JSON: cycles between packages and modules, imports against the layers.

    python scripts/import_graph.py                 # this checkout
    python scripts/import_graph.py --root DIR      # another one, e.g. an older commit: git archive REV | tar -x -C DIR

The graph is grimp's (every import statement, those inside functions and under TYPE_CHECKING included) over the
installed names (``scripts/check_layers.py`` lays the tree out). Packages are the top-level modules of
``rina_logs`` with ``replay.twin`` and ``robots.go1`` on their own; the root package (``rina_logs/__init__.py``,
which re-exports the Python API) is left out of the package cycles, since every ``from rina_logs import
__version__`` would otherwise join it to all of them. ``against_layers`` lists the direct imports whose target
sits in a higher layer of this checkout's ``flow`` contract than the importer; a module the contract does not
name takes the layer of its nearest named relative (its ancestor, else a sibling), so an older tree can be
measured against today's layers; the root package counts as the API layer.
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import tomllib
from collections import defaultdict
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from check_layers import FLOW_CONTRACT, PACKAGE, _layer_modules, materialise


def group(module: str) -> str:
    """Return the package a module counts under."""
    parts = module.split(".")
    if len(parts) > 2 and (parts[1], parts[2]) in {("replay", "twin"), ("robots", "go1")}:
        return ".".join(parts[:3])
    return ".".join(parts[:2])


def cycles(edges: dict[str, set[str]]) -> list[list[str]]:
    """Return the strongly connected components of more than one node (Tarjan, iterative), each sorted."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on: set[str] = set()
    out: list[list[str]] = []
    nodes = sorted(set(edges) | {w for targets in edges.values() for w in targets})
    for root in nodes:
        if root in index:
            continue
        work = [(root, iter(sorted(edges.get(root, ()))))]
        index[root] = low[root] = len(index)
        stack.append(root)
        on.add(root)
        while work:
            v, it = work[-1]
            w = next(it, None)
            if w is not None:
                if w not in index:
                    index[w] = low[w] = len(index)
                    stack.append(w)
                    on.add(w)
                    work.append((w, iter(sorted(edges.get(w, ())))))
                elif w in on:
                    low[v] = min(low[v], index[w])
                continue
            work.pop()
            if work:
                low[work[-1][0]] = min(low[work[-1][0]], low[v])
            if low[v] == index[v]:
                comp = []
                while True:
                    w = stack.pop()
                    on.discard(w)
                    comp.append(w)
                    if w == v:
                        break
                if len(comp) > 1:
                    out.append(sorted(comp))
    return sorted(out)


def layer_of(module: str, rank: dict[str, int]) -> int | None:
    """Return the layer rank of a module (higher is higher), by its nearest relative the contract names."""
    if module == PACKAGE:
        return max(rank.values())
    parts = module.split(".")
    for k in range(len(parts), 1, -1):
        name = ".".join(parts[:k])
        if name in rank:
            return rank[name]
        siblings = [r for n, r in rank.items() if n.rsplit(".", 1)[0] == name and n != module]
        if k < len(parts) and siblings:
            return max(siblings)
    return None


def main(argv: list[str] | None = None) -> int:
    """Print the facts; return 0."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--root", type=Path, default=Path(__file__).resolve().parents[1], help="checkout to read")
    here = Path(__file__).resolve().parents[1] / "pyproject.toml"
    parser.add_argument("--contract", type=Path, default=here, help="pyproject.toml giving the layers")
    args = parser.parse_args(argv)
    contracts = tomllib.loads(args.contract.read_text())["tool"]["importlinter"]["contracts"]
    layers = next(c for c in contracts if c.get("id") == FLOW_CONTRACT)["layers"]
    rank = {m: i for i, layer in enumerate(reversed(layers)) for m in _layer_modules(layer)}
    with tempfile.TemporaryDirectory(prefix="rina-logs-graph-") as tmp:
        tree = materialise(args.root.resolve(), Path(tmp))
        sys.path.insert(0, str(tree))
        import grimp

        graph = grimp.build_graph(PACKAGE, cache_dir=None)
        direct = {m: set(graph.find_modules_directly_imported_by(m)) for m in graph.modules}
    packages: dict[str, set[str]] = defaultdict(set)
    for m, targets in direct.items():
        for t in targets:
            if group(m) != group(t) and PACKAGE not in (m, t):
                packages[group(m)].add(group(t))
    against = []
    for m in sorted(direct):
        for t in sorted(direct[m]):
            a, b = layer_of(m, rank), layer_of(t, rank)
            if a is not None and b is not None and b > a:
                against.append(f"{m} -> {t}")
    facts = {
        "modules": len(direct),
        "imports": sum(len(t) for t in direct.values()),
        "package_cycles": cycles(packages),
        "module_cycles": [c if len(c) <= 8 else [*c[:8], f"... {len(c)} modules"] for c in cycles(direct)],
        "against_layers": against,
    }
    print(json.dumps(facts, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
