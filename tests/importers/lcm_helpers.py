"""Helpers for the LCM tests: lcm-gen's own Python code for a type (an encoder independent of ours), log writing."""

from __future__ import annotations

import importlib.util
import subprocess
import sys
from pathlib import Path
from types import ModuleType
from typing import Any

import lcm

LCM_GEN = Path(lcm.LCM_BIN_DIR) / "lcm-gen"
BUNDLED = Path(__file__).resolve().parents[2] / "importers" / "lcm_types"


def lcm_gen_classes(tmp_path: Path, *lcm_files: Path, dotted: bool = False) -> dict[str, Any]:
    """Return struct name -> the class lcm-gen generates for it.

    Loaded from their files (``dotted=False``: types with no nested structs, whatever their package is called),
    or imported by package name with the output folder on sys.path (``dotted=True``: nested types import
    their package; give such a test's types a package name no other module has).
    """
    out = tmp_path / f"lcmgen{len(list(tmp_path.glob('lcmgen*')))}"
    out.mkdir()
    for f in lcm_files:  # one call per file: lcm-gen carries one file's package over to the next
        subprocess.run([str(LCM_GEN), "-p", "--ppath", str(out), str(f)], check=True, capture_output=True)
    classes: dict[str, Any] = {}
    if dotted:
        sys.path.insert(0, str(out))
    try:
        for py in sorted(out.rglob("*_t.py")) + sorted(out.rglob("*_lcmt.py")):
            if dotted:
                mod = importlib.import_module(".".join(py.relative_to(out).with_suffix("").parts))
            else:
                mod = _load(py, f"_lcmgen_{out.name}_{py.stem}")
            classes[py.stem] = getattr(mod, py.stem)
    finally:
        if dotted:
            sys.path.remove(str(out))
    return classes


def _load(path: Path, name: str) -> ModuleType:
    spec = importlib.util.spec_from_file_location(name, path)
    assert spec is not None and spec.loader is not None
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def write_events(path: Path, events: list[tuple[int, str, bytes]]) -> Path:
    """Write (utime µs, channel, bytes) events with lcm's EventLog; return the path."""
    log = lcm.EventLog(str(path), "w", overwrite=True)
    try:
        for utime, channel, data in events:
            log.write_event(utime, channel, data)
    finally:
        log.close()
    return path
