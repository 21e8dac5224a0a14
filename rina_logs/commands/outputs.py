"""Checks every command makes on its inputs and its ``--out`` before doing any work.

One place for the rules, so that every command answers the same mistakes the same way, in one line
and before minutes of estimation or training: an input that is not there; ``--out`` naming a file where
a folder is needed (or a folder where a file is needed); ``--out`` (or one of the files it would get)
being an input; an existing output without ``--force``. :func:`removed_if_empty` takes back a folder
the command created when nothing was written into it.
"""

from __future__ import annotations

import contextlib
from collections.abc import Collection, Iterable, Iterator, Sequence
from pathlib import Path

from rina_logs import storage
from rina_logs.errors import ConfigError, OutputExists, RinaLogsError, UnsupportedFormat
from rina_logs.storage import Location


def _same(a: Path, b: Path) -> bool:
    return a.resolve() == b.resolve()


def require_inputs(paths: Iterable[Path | str]) -> None:
    """Raise ``RinaLogsError`` naming the first input that does not exist; return None when all do."""
    for p in map(Path, paths):
        if not p.exists():
            raise RinaLogsError("no such file or folder", path=p)


def _not_an_input(out: Path, inputs: Sequence[Path], flag: str) -> None:
    for inp in inputs:
        if _same(out, inp):
            raise OutputExists(
                f"{flag} is also an input; it would be overwritten; choose another {flag}", path=out, replaceable=False
            )


def check_out_folder(
    out: Location, *, force: bool, inputs: Sequence[Path | str] = (), targets: Iterable[Location] = (),
    flag: str = "--out",
) -> None:  # fmt: skip
    """Check a folder that will receive ``targets`` (files or subfolders); return None or raise ``OutputExists``.

    ``out`` must not be an existing file nor an input; no target may be an input; an existing target
    needs ``force``. At a URL (``rina_logs.storage``) the same checks are made there, an input by its URL.
    """
    if not isinstance(out, Path):
        if storage.exists(out) and not storage.is_dir(out):
            raise OutputExists(f"{flag} names an existing file, but it must be a folder; give a folder name",
                               path=out, replaceable=False)  # fmt: skip
        urls = {str(p) for p in inputs}
        for target in [out, *targets]:
            if str(target) in urls:
                raise OutputExists(f"{flag} is also an input; choose another {flag}", path=target, replaceable=False)
            if target != out and storage.exists(target) and not force:
                raise OutputExists("output exists", path=target)
        return
    ins = [Path(p) for p in inputs]
    if out.exists() and not out.is_dir():
        raise OutputExists(
            f"{flag} names an existing file, but it must be a folder; give a folder name", path=out, replaceable=False
        )
    _not_an_input(out, ins, flag)
    for target in map(Path, targets):
        for inp in ins:
            if _same(target, inp):
                raise OutputExists(
                    f"the output would replace the input {inp}; choose another {flag}", path=target, replaceable=False
                )
        if target.exists() and not force:
            raise OutputExists("output exists", path=target)  # the CLI adds "; pass --force to replace it"


def check_new_folder(
    out: Path, *, force: bool, inputs: Sequence[Path | str] = (), flag: str = "--out", ignore: Collection[str] = ()
) -> None:
    """Check a folder that is itself the output (a model, a dataset); return None or raise ``OutputExists``.

    An existing empty folder is taken as it is; one with files in it needs ``force``. Entries named in ``ignore``
    (an interrupted build's own work folder) do not count.
    """
    if out.exists() and not out.is_dir():
        raise OutputExists(
            f"{flag} names an existing file, but it must be a folder; give a folder name", path=out, replaceable=False
        )
    _not_an_input(out, [Path(p) for p in inputs], flag)
    if out.is_dir() and any(p.name not in ignore for p in out.iterdir()) and not force:
        raise OutputExists("output folder exists", path=out)


def check_out_file(
    out: Path,
    *,
    force: bool,
    inputs: Sequence[Path | str] = (),
    suffixes: Sequence[str] = (),
    folders: bool = False,
    flag: str = "--out",
) -> None:
    """Check an output file; return None or raise ``ConfigError``/``OutputExists``.

    ``suffixes`` (lower case, with the dot) are the allowed endings, ``""`` for none; ``folders``: an
    output without a suffix is a folder (a ROS 2 bag), so an existing folder is not a mistake.
    """
    if suffixes and out.suffix.lower() not in suffixes:
        allowed = ", ".join(s or "no suffix (a folder)" for s in suffixes)
        got = repr(out.suffix) if out.suffix else "no suffix"
        raise ConfigError(f"{flag} must end in one of {allowed}; got {got}", path=out)
    if out.is_dir() and not (folders and not out.suffix):
        raise OutputExists(
            f"{flag} names an existing folder, but it must be a file; give a file name", path=out, replaceable=False
        )
    if out.exists() and not out.is_dir() and folders and not out.suffix:
        raise OutputExists(f"{flag} names an existing file, but this output is a folder", path=out, replaceable=False)
    _not_an_input(out, [Path(p) for p in inputs], flag)
    if out.exists() and not force:
        raise OutputExists("output exists", path=out)


def run_targets(out: Location, names: Sequence[str], *, flag: str = "--out") -> tuple[Location, list[Location]]:
    """Return the output folder and one Run target per name: ``out/<name>``, or ``out`` itself for one Run file.

    ``--out run.parquet`` with one input writes that file (what a user with one log means); with several inputs
    it is an error, as a .parquet file holds one Run. An existing folder named ``*.parquet`` stays a folder.
    """
    single = storage.name_of(out).endswith(".parquet") and not storage.is_dir(out)
    if not single:
        return out, [storage.join(out, n) for n in names]
    if len(names) != 1:
        raise ConfigError(
            f"{flag} {out}: a .parquet file holds one Run, but {len(names)} inputs were given; give a folder"
        )
    return storage.parent(out), [out]


def runs_in(paths: Iterable[Location]) -> list[Location]:
    """Return the Run files named by ``paths``: files as given, folders expanded to their ``*.parquet`` (sorted).

    A path or a URL (``rina_logs.storage``; a str is a path unless it is a URL): a folder at a URL is listed there.
    A raw log (or a folder of raw logs and no Runs) raises ``UnsupportedFormat`` saying to import it first.
    """
    from rina_logs.importers.base import LOG_SUFFIXES  # the suffixes `import` reads

    found: list[Location] = []
    for p in map(storage.location, paths):
        suffix = Path(storage.name_of(p)).suffix.lower()
        if storage.is_dir(p):
            children = storage.entries(p)
            runs = [c for c, folder in children if not folder and Path(storage.name_of(c)).suffix.lower() == ".parquet"]
            if not runs:
                names = [storage.name_of(c) for c, folder in children if not folder]
                raw = "metadata.yaml" in names or any(Path(n).suffix.lower() in LOG_SUFFIXES for n in names)
                what = "raw logs, not Runs" if raw else "no Runs (.parquet files)"
                hint = f"; import them first: rina-logs import {p} --out DIR" if raw else ""
                raise UnsupportedFormat(f"folder holds {what}{hint}", path=p)
            found.extend(runs)
        elif suffix in LOG_SUFFIXES:
            raise UnsupportedFormat(
                f"this is a raw {suffix.lstrip('.')} log, not a Run; import it first: rina-logs import {p} --out DIR",
                path=p,
            )
        else:
            found.append(p)
    return found


@contextlib.contextmanager
def removed_if_empty(out: Location) -> Iterator[None]:
    """Yield; afterwards remove ``out`` (a path or a URL) if it did not exist before and holds no output now.

    The batch layer's empty resume folder (``.tasks``) does not count as output.
    """
    from rina_logs.execution import SIDECAR_DIR

    existed = storage.exists(out)
    try:
        yield
    finally:
        with contextlib.suppress(OSError, RinaLogsError):
            if not existed and storage.is_dir(out):
                tasks = storage.join(out, SIDECAR_DIR)
                if storage.is_dir(tasks) and not storage.entries(tasks):
                    storage.remove(tasks)
                if not storage.entries(out):
                    storage.remove(out)


__all__ = [
    "check_new_folder", "check_out_file", "check_out_folder", "removed_if_empty", "require_inputs", "runs_in",
]  # fmt: skip
