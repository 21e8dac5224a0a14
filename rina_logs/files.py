"""File helpers below every stage: content hashes, and atomic writes whose temp files carry the writer's pid.

A write goes to a hidden temp file beside its target and is renamed onto it, so a reader never sees half a
file; the pid in the temp name lets the next writer of the same target remove a dead writer's leftovers.
"""

from __future__ import annotations

import glob
import hashlib
import os
import re
import shutil
import tempfile
from collections.abc import Callable, Iterable
from datetime import UTC, datetime
from pathlib import Path

from rina_logs.errors import OutputExists


def sha256_file(path: str | Path, chunk: int = 1 << 20) -> str:
    """Return the hex sha256 of a file, read in chunks."""
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        while block := fh.read(chunk):
            h.update(block)
    return h.hexdigest()


_LEGACY_TEMP_AGE_S = 3600.0  # temp names without a writer pid (older versions): removed once this old


def temp_prefix(target: Path, kind: str = "") -> str:
    """Return the name prefix of this process's temp files for ``target``: hidden, beside it, with our pid.

    The pid lets the next writer of the same target tell a dead writer's leftovers (SIGKILL, power loss)
    from a live one's and remove them (``clean_stale_temps``).
    """
    return f".{target.name}.{kind}{os.getpid()}-"


def _pid_alive(pid: int) -> bool:
    if pid == os.getpid():
        return True
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except (PermissionError, OverflowError, OSError):
        return True  # someone else's live process (or an odd pid): leave its files alone
    return True


def clean_stale_temps(target: Path) -> list[Path]:
    """Return the temp files and spill folders of dead writers of ``target`` that were removed beside it."""
    folder = target.parent
    if not folder.is_dir():
        return []
    name = re.escape(target.name)
    with_pid = re.compile(rf"\.{name}\.(?:spill-)?(\d+)-[^/]*")
    legacy = re.compile(rf"\.{name}\.(?:spill-[A-Za-z0-9_]+|[A-Za-z0-9_]+\.tmp)")
    removed: list[Path] = []
    now = datetime.now(UTC).timestamp()
    for entry in folder.glob(f".{glob.escape(target.name)}.*"):
        m = with_pid.fullmatch(entry.name)
        try:
            stale = (
                (not _pid_alive(int(m.group(1))))
                if m
                else bool(legacy.fullmatch(entry.name) and now - entry.lstat().st_mtime > _LEGACY_TEMP_AGE_S)
            )
            if not stale:
                continue
            if entry.is_dir() and not entry.is_symlink():
                shutil.rmtree(entry)
            else:
                entry.unlink()
        except OSError:
            continue  # gone meanwhile, or not ours to remove: never fail a write over a leftover
        removed.append(entry)
    return removed


def atomic_write(
    path: str | Path, write: Callable[[Path], object], *, inputs: Iterable[str | Path] = (), overwrite: bool = True
) -> Path:
    """Return ``path`` after ``write(tmp)`` filled a temp file beside it that was then renamed onto it."""
    target = Path(path)
    check_target(target, inputs, overwrite)
    target.parent.mkdir(parents=True, exist_ok=True)
    clean_stale_temps(target)
    fd, name = tempfile.mkstemp(prefix=temp_prefix(target), suffix=".tmp", dir=target.parent)
    os.close(fd)
    tmp = Path(name)
    try:
        write(tmp)
        os.chmod(tmp, umask_mode())
        os.replace(tmp, target)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    return target


def atomic_write_bytes(
    path: str | Path, data: bytes, *, inputs: Iterable[str | Path] = (), overwrite: bool = True
) -> Path:
    """Write bytes to ``path`` atomically (temp file in the same folder, then rename)."""
    return atomic_write(path, lambda tmp: tmp.write_bytes(data), inputs=inputs, overwrite=overwrite)


def umask_mode() -> int:
    """Return the mode bits a new file gets under the current umask (mkstemp makes 0600 files)."""
    mask = os.umask(0)
    os.umask(mask)
    return 0o666 & ~mask


def check_target(target: Path, inputs: Iterable[str | Path], overwrite: bool) -> None:
    """Raise OutputExists when ``target`` is one of ``inputs``, or exists and ``overwrite`` is false."""
    resolved = target.resolve()
    for inp in inputs:
        if Path(inp).resolve() == resolved:
            raise OutputExists("refusing to overwrite an input file", path=target, replaceable=False)
    if target.exists() and not overwrite:
        raise OutputExists(path=target)
