"""Print, as JSON, the packages whose version differs between the lock and a freshly resolved set."""

from __future__ import annotations

import json
import re
import sys
from pathlib import Path

_PIN = re.compile(r"^([A-Za-z0-9_.\-]+)==([^\s\\;]+)")


def read_pins(path: Path) -> dict[str, str]:
    """Return {normalised name: version} for every `name==version` line of a requirements file."""
    pins: dict[str, str] = {}
    for line in path.read_text(encoding="utf-8").splitlines():
        match = _PIN.match(line.strip())
        if match:
            pins[re.sub(r"[-_.]+", "-", match.group(1)).lower()] = match.group(2)
    return pins


def main(argv: list[str]) -> int:
    locked, latest = read_pins(Path(argv[0])), read_pins(Path(argv[1]))
    changed = {
        name: {"locked": locked.get(name), "latest": latest.get(name)}
        for name in sorted(set(locked) | set(latest))
        if locked.get(name) != latest.get(name)
    }
    print(json.dumps({"packages_locked": len(locked), "packages_latest": len(latest), "changed": changed}, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
