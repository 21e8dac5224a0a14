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

import copy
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
_URL = re.compile(r"^[A-Za-z][A-Za-z0-9+.-]*(://|::[A-Za-z])")  # also a chain: simplecache::s3://...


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
        protocol = url.split("://", 1)[0].split("::", 1)[0]
        if str(err).startswith("Protocol not known"):
            raise ConfigError(f"protocol {protocol!r} is not known to fsspec", path=url) from None
        raise ConfigError(f"not a usable URL: {err}", path=url) from None


def _is_local(fs: Any) -> bool:
    protocol = fs.protocol if isinstance(fs.protocol, tuple) else (fs.protocol,)
    return "file" in protocol or "local" in protocol


def _split(url: str) -> tuple[str, str]:
    """Return (the first URL of a chain, the rest with its ``::``): ``dir://a/b::file:///root`` -> ``dir://a/b``."""
    head, sep, rest = url.partition("::")
    return head, sep + rest


def join(folder: Location, name: str) -> Location:
    """Return ``folder``/``name`` for a Path or a URL (of a chain, its first URL's path is the one extended)."""
    if isinstance(folder, Path):
        return folder / name
    head, tail = _split(folder)
    return f"{head.rstrip('/')}/{name}{tail}"


def name_of(loc: Location) -> str:
    """Return the last part of the path ``loc`` names (a file's or a folder's name)."""
    if isinstance(loc, Path):
        return loc.name
    head, _ = _split(loc)
    return head.split("://", 1)[-1].rstrip("/").rsplit("/", 1)[-1]


def parent(loc: Location) -> Location:
    """Return the folder that holds ``loc``."""
    if isinstance(loc, Path):
        return loc.parent
    head, tail = _split(loc)
    return head.rstrip("/").rsplit("/", 1)[0] + tail


def key(loc: Location) -> str:
    """Return the text that identifies ``loc`` in catalogs and selections: a resolved path, or the URL."""
    return str(loc.resolve()) if isinstance(loc, Path) else loc


def exists(loc: Location) -> bool:
    """Return whether a file or folder is at ``loc``."""
    if isinstance(loc, Path):
        return loc.exists()
    fs, path = filesystem(loc)
    return bool(fs.exists(path))


def is_dir(loc: Location) -> bool:
    """Return whether ``loc`` is a folder."""
    if isinstance(loc, Path):
        return loc.is_dir()
    fs, path = filesystem(loc)
    return bool(fs.isdir(path))


def runs_at(loc: Location) -> list[Location]:
    """Return the ``*.parquet`` files in the folder ``loc`` (sorted), or ``[loc]`` when it is a file."""
    if isinstance(loc, Path):
        return sorted(p for p in loc.glob("*.parquet") if p.is_file()) if loc.is_dir() else [loc]
    return [c for c, folder in entries(loc) if not folder and name_of(c).endswith(".parquet")] or (
        [] if is_dir(loc) else [loc]
    )


def entries(loc: Location) -> list[tuple[Location, bool]]:
    """Return (child, is a folder) for everything in the folder ``loc``, sorted by name."""
    if isinstance(loc, Path):
        return [(c, c.is_dir()) for c in sorted(loc.iterdir())]
    fs, path = filesystem(loc)
    if not fs.isdir(path):
        return []
    found = [(str(e["name"]).rstrip("/").rsplit("/", 1)[-1], e.get("type") == "directory")
             for e in fs.ls(path, detail=True)]  # fmt: skip
    return [(join(loc, n), d) for n, d in sorted(found) if n]


def walk(loc: Location, suffix: str = "") -> list[Location]:
    """Return every file under the folder ``loc`` whose name ends in ``suffix`` (sorted), skipping hidden folders."""
    out: list[Location] = []
    for child, folder in entries(loc):
        if folder:
            out += [] if name_of(child).startswith(".") else walk(child, suffix)
        elif name_of(child).endswith(suffix):
            out.append(child)
    return out


def read_bytes(loc: Location) -> bytes:
    """Return the contents of the file at ``loc``."""
    if isinstance(loc, Path):
        return loc.read_bytes()
    fs, path = filesystem(loc)
    if not fs.isfile(path):
        raise RinaLogsError("no such file", path=loc)
    return bytes(fs.cat_file(path))


@contextmanager
def opened(loc: Location) -> Iterator[Any]:
    """Yield a binary file object with random access on ``loc`` (a Parquet footer is read without the data)."""
    if isinstance(loc, Path):
        with open(loc, "rb") as fh:
            yield fh
        return
    fs, path = filesystem(loc)
    if not fs.isfile(path):
        raise RinaLogsError("no such file", path=loc)
    with fs.open(path, "rb") as fh:
        yield fh


def write_bytes(loc: Location, data: bytes) -> None:
    """Write ``data`` to ``loc`` whole and atomically (a temporary name then a rename, or one put)."""
    if isinstance(loc, Path):
        from rina_logs.files import atomic_write_bytes

        atomic_write_bytes(loc, data, overwrite=True)
        return
    with staged_output(loc) as local:
        local.write_bytes(data)


def remove(loc: Location, *, recursive: bool = False) -> None:
    """Remove the file (or, ``recursive``, the folder) at ``loc`` if it is there."""
    if isinstance(loc, Path):
        if loc.is_dir():
            if recursive:
                import shutil

                shutil.rmtree(loc, ignore_errors=True)
            else:
                loc.rmdir()
        else:
            loc.unlink(missing_ok=True)
        return
    fs, path = filesystem(loc)
    if fs.isdir(path) and not recursive:
        fs.rmdir(path)
    elif fs.exists(path):
        fs.rm(path, recursive=recursive)


def stem(loc: Location) -> str:
    """Return the file name of ``loc`` without its suffix."""
    return Path(name_of(loc)).stem


def sha256(loc: Location, chunk: int = 1 << 20) -> str:
    """Return the hex sha256 of the file at ``loc``, streamed (a URL's file is not copied for it).

    A folder (a ROS 2 bag): the sha256 of its files' relative names and contents, as for a local folder.
    """
    import hashlib

    if isinstance(loc, Path):
        from rina_logs.files import sha256_file

        return sha256_file(loc, chunk)
    fs, path = filesystem(loc)
    h = hashlib.sha256()
    if fs.isdir(path):
        for child in sorted(walk(loc), key=lambda c: _relative(c, loc)):
            h.update(_relative(child, loc).encode())
            h.update(bytes.fromhex(sha256(child, chunk)))
        return h.hexdigest()
    if not fs.isfile(path):
        raise RinaLogsError("no such file", path=loc)
    with fs.open(path, "rb") as fh:
        while block := fh.read(chunk):
            h.update(block)
    return h.hexdigest()


@contextmanager
def local_input(loc: Location) -> Iterator[Path]:
    """Yield a local path holding the file (or folder) at ``loc``: itself, or a temporary copy removed afterwards."""
    if isinstance(loc, Path):
        yield loc
        return
    fs, path = filesystem(loc)
    if not fs.exists(path):
        raise RinaLogsError("no such file or folder", path=loc)
    with tempfile.TemporaryDirectory(prefix="rina-logs-in-") as tmp:
        local = Path(tmp) / (name_of(loc) or "input")
        if fs.isdir(path):
            local.mkdir()
            for child in walk(loc):  # a folder's files one by one, under their relative names
                rel = _relative(child, loc)
                (local / rel).parent.mkdir(parents=True, exist_ok=True)
                fs.get_file(filesystem(str(child))[1], str(local / rel))
        else:
            fs.get_file(path, str(local))
        yield local


@contextmanager
def named_as(local: Path, loc: Location) -> Iterator[None]:
    """Yield; an error raised inside that names the local copy ``local`` of ``loc`` is re-raised naming ``loc``."""
    try:
        yield
    except RinaLogsError as err:
        if local == loc or err.path is None:
            raise
        renamed = copy.copy(err)
        renamed.path = loc
        renamed.args = tuple(str(a).replace(str(local), str(loc)) for a in err.args)
        raise renamed from None


@contextmanager
def staged_output(loc: Location) -> Iterator[Path]:
    """Yield a local path to write the output to; on success it is sent to ``loc`` whole, atomically.

    For a Path the caller writes ``loc`` itself (its writers are atomic); for a URL, into a local temporary
    file that is then put (see the module docstring). Nothing is sent when the body fails.
    """
    if isinstance(loc, Path):
        yield loc
        return
    filesystem(loc)  # a bad URL fails before the work
    with tempfile.TemporaryDirectory(prefix="rina-logs-out-") as tmp:
        local = Path(tmp) / name_of(loc)
        yield local
        send(local, loc)


def send(local: Path, loc: str) -> None:
    """Put the local file or folder ``local`` at the URL ``loc`` whole (see the module docstring).

    Object store: one put per file. Elsewhere: put under a temporary name beside ``loc``, then rename; a folder
    that is replaced is moved aside first and removed after, so ``loc`` holds the old or the new, never a mix.
    """
    fs, path = filesystem(loc)
    protocol = fs.protocol if isinstance(fs.protocol, tuple) else (fs.protocol,)
    path = path.rstrip("/")
    folder, _, name = path.rpartition("/")
    if folder:
        fs.makedirs(folder, exist_ok=True)
    files = sorted(p for p in local.rglob("*") if p.is_file()) if local.is_dir() else [local]

    def put(to: str) -> None:
        for f in files:
            target = f"{to}/{f.relative_to(local).as_posix()}" if local.is_dir() else to
            fs.makedirs(target.rpartition("/")[0] or ".", exist_ok=True)
            fs.put_file(str(f), target)

    if OBJECT_STORES.intersection(protocol):
        put(path)
        return
    tmp = f"{folder}/.{name}.{os.getpid()}-upload" if folder else f".{name}.{os.getpid()}-upload"
    aside = f"{tmp[: -len('upload')]}old" if local.is_dir() and fs.exists(path) else None
    try:
        put(tmp)
        if aside is not None:
            fs.mv(path, aside, recursive=True)
        fs.mv(tmp, path, recursive=local.is_dir())
    except BaseException:
        if fs.exists(tmp):
            fs.rm(tmp, recursive=True)
        if aside is not None and fs.exists(aside) and not fs.exists(path):
            fs.mv(aside, path, recursive=True)
        raise
    if aside is not None:
        fs.rm(aside, recursive=True)


def _relative(child: Location, base: Location) -> str:
    """Return the name of ``child`` relative to the folder ``base`` (both under the same file system)."""
    if isinstance(child, Path) and isinstance(base, Path):
        return child.relative_to(base).as_posix()
    return _split(str(child))[0][len(_split(str(base))[0].rstrip("/")) + 1 :]


__all__ = ["Location", "entries", "exists", "filesystem", "is_dir", "is_url", "join", "key", "local_input",
           "location", "name_of", "named_as", "opened", "parent", "read_bytes", "remove", "runs_at", "send", "sha256",
           "staged_output", "stem", "walk", "write_bytes"]  # fmt: skip
