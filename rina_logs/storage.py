"""Inputs and outputs named by a path or an fsspec URL (``file://``, ``s3://``, ``gs://``, ... where fsspec has it).

A batch task runs on a worker that may be another machine: it reads its input where it lies and writes its output
there itself, so no data passes through the scheduler. A plain path or a ``file://`` URL is the local (or shared)
file system and is used in place. Any other URL goes through fsspec: the input is copied to a temporary local
file for the reader (the readers need random access: Parquet footers, MCAP summaries), the output is written
locally and then sent: for an object store with one ``put`` (an object appears whole or not at all), for any
other file system to a temporary name in the same folder that is then renamed, as ``run.atomic_write`` does
locally. A protocol whose implementation is not installed is a one-line error naming the package.
"""

from __future__ import annotations

import os
import re
import tempfile
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

from rina_logs.errors import ConfigError, RinaLogsError

Location = Path | str  # a str only for a URL that is not file://
OBJECT_STORES = frozenset({"s3", "s3a", "gs", "gcs", "az", "abfs", "abfss", "oss"})  # a put is atomic there
_URL = re.compile(r"^[A-Za-z][A-Za-z0-9+.-]*://")


def is_url(text: str | Path) -> bool:
    """Return whether ``text`` is a URL (``scheme://...``) rather than a path."""
    return isinstance(text, str) and bool(_URL.match(text))


def location(text: str | Path) -> Location:
    """Return a Path for a path or a ``file://`` URL, the URL itself for any other protocol (checked now)."""
    if not is_url(text):
        return Path(text)
    fs, path = filesystem(str(text))
    if _is_local(fs):
        return Path(path)
    return str(text)


def filesystem(url: str) -> tuple[Any, str]:
    """Return (fsspec file system, path within it) of ``url``; a missing implementation names its package."""
    import fsspec.core  # type: ignore[import-untyped]  # fsspec ships no type information

    try:
        fs, path = fsspec.core.url_to_fs(url)
        return fs, str(path)
    except ImportError as err:  # fsspec's own message names the package, e.g. "Install s3fs to access S3"
        protocol = url.split("://", 1)[0]
        raise ConfigError(f"protocol {protocol!r} is not available here: {err}", path=url) from None
    except ValueError as err:
        raise ConfigError(f"not a usable URL: {err}", path=url) from None


def _is_local(fs: Any) -> bool:
    protocol = fs.protocol if isinstance(fs.protocol, tuple) else (fs.protocol,)
    return "file" in protocol or "local" in protocol


def join(folder: Location, name: str) -> Location:
    """Return ``folder``/``name`` for a Path or a URL."""
    return folder / name if isinstance(folder, Path) else f"{folder.rstrip('/')}/{name}"


def exists(loc: Location) -> bool:
    """Return whether a file or folder is at ``loc``."""
    if isinstance(loc, Path):
        return loc.exists()
    fs, path = filesystem(loc)
    return bool(fs.exists(path))


def runs_at(loc: Location) -> list[Location]:
    """Return the ``*.parquet`` files in the folder ``loc`` (sorted), or ``[loc]`` when it is a file."""
    if isinstance(loc, Path):
        return sorted(p for p in loc.glob("*.parquet") if p.is_file()) if loc.is_dir() else [loc]
    fs, path = filesystem(loc)
    if not fs.isdir(path):
        return [loc]
    names = sorted(str(p).rsplit("/", 1)[-1] for p in fs.glob(f"{path.rstrip('/')}/*.parquet"))
    return [join(loc, n) for n in names]


def stem(loc: Location) -> str:
    """Return the file name of ``loc`` without its suffix."""
    return Path(loc).stem if isinstance(loc, Path) else Path(loc.rsplit("/", 1)[-1]).stem


def sha256(loc: Location, chunk: int = 1 << 20) -> str:
    """Return the hex sha256 of the file at ``loc``, streamed (a URL's file is not copied for it)."""
    import hashlib

    if isinstance(loc, Path):
        from rina_logs.files import sha256_file

        return sha256_file(loc, chunk)
    fs, path = filesystem(loc)
    if not fs.isfile(path):
        raise RinaLogsError("no such file", path=loc)
    h = hashlib.sha256()
    with fs.open(path, "rb") as fh:
        while block := fh.read(chunk):
            h.update(block)
    return h.hexdigest()


@contextmanager
def local_input(loc: Location) -> Iterator[Path]:
    """Yield a local path holding the file at ``loc``: itself, or a temporary copy removed afterwards."""
    if isinstance(loc, Path):
        yield loc
        return
    fs, path = filesystem(loc)
    if not fs.exists(path):
        raise RinaLogsError("no such file", path=loc)
    with tempfile.TemporaryDirectory(prefix="rina-logs-in-") as tmp:
        local = Path(tmp) / Path(path).name
        fs.get_file(path, str(local))
        yield local


@contextmanager
def staged_output(loc: Location) -> Iterator[Path]:
    """Yield a local path to write the output to; on success it is sent to ``loc`` whole, atomically.

    For a Path the caller writes ``loc`` itself (its writers are atomic); for a URL, into a local temporary
    file that is then put (see the module docstring). Nothing is sent when the body fails.
    """
    if isinstance(loc, Path):
        yield loc
        return
    _, path = filesystem(loc)
    with tempfile.TemporaryDirectory(prefix="rina-logs-out-") as tmp:
        local = Path(tmp) / Path(path).name
        yield local
        send(local, loc)


def send(local: Path, loc: str) -> None:
    """Put the local file ``local`` at the URL ``loc``: one put on an object store, else put then rename."""
    fs, path = filesystem(loc)
    protocol = fs.protocol if isinstance(fs.protocol, tuple) else (fs.protocol,)
    parent = path.rsplit("/", 1)[0] if "/" in path else ""
    if parent:
        fs.makedirs(parent, exist_ok=True)
    if OBJECT_STORES.intersection(protocol):
        fs.put_file(str(local), path)
        return
    tmp = f"{parent}/.{Path(path).name}.{os.getpid()}-upload" if parent else f".{Path(path).name}.upload"
    fs.put_file(str(local), tmp)
    try:
        fs.mv(tmp, path)
    except BaseException:
        fs.rm(tmp)
        raise


__all__ = ["Location", "exists", "filesystem", "is_url", "join", "local_input", "location", "runs_at",
           "send", "sha256", "staged_output", "stem"]  # fmt: skip
