"""YAML from untrusted files with its cost bounded: file size, expanded node count, nesting, scalar size.

A ROS 2 bag's metadata.yaml is parsed by us (and, for compressed bags, again by rosbags), so a file
that expands into gigabytes through nested aliases ("billion laughs") or a 50 MB scalar must be
refused before any full parse. The event stream is walked once, counting each node as many times as
aliases repeat it, and stops at the first bound crossed; only then is the document loaded (safe loader).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from ruamel.yaml import YAML
from ruamel.yaml.error import YAMLError
from ruamel.yaml.events import (
    AliasEvent,
    CollectionEndEvent,
    CollectionStartEvent,
    DocumentStartEvent,
    ScalarEvent,
)

from rina_logs.errors import CorruptLog

MAX_BYTES = 512 << 10  # a bag with hundreds of topics and thousands of split files stays far below
MAX_NODES = 100_000  # after alias expansion; a real metadata.yaml has a few thousand
MAX_DEPTH = 64
MAX_SCALAR = 256 << 10  # offered_qos_profiles strings are the longest, a few KiB


def load_yaml_file(path: Path, *, what: str | None = None) -> Any:
    """Return the single YAML document in ``path`` (safe loader) after checking it stays within the bounds."""
    name = what or path.name
    try:
        size = path.stat().st_size
        if size > MAX_BYTES:
            raise CorruptLog(f"{name} is {size} bytes; refusing more than {MAX_BYTES}", path=path)
        with open(path, "rb") as fh:
            data = fh.read(MAX_BYTES + 1)
    except OSError as err:
        raise CorruptLog(f"cannot read {name}: {type(err).__name__}: {err.strerror or err}", path=path) from err
    if len(data) > MAX_BYTES:  # grew, or a special file that stat says nothing about
        raise CorruptLog(f"{name} holds more than {MAX_BYTES} bytes", path=path)
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError as err:
        raise CorruptLog(f"{name} is not UTF-8 text (byte {err.start})", path=path) from err
    return load_yaml_text(text, path=path, what=name)


def load_yaml_text(text: str, *, path: Path | None = None, what: str = "YAML") -> Any:
    """Return the single YAML document in ``text`` (safe loader) after checking it stays within the bounds."""
    try:
        if "&" in text or "*" in text or len(text) > MAX_SCALAR:  # only anchors expand; the walk is pure Python
            _check_events(text, path, what)
        return YAML(typ="safe", pure=True).load(text)
    except CorruptLog:
        raise
    except (YAMLError, ValueError, TypeError, RecursionError) as err:
        first = (str(err).strip().splitlines() or [type(err).__name__])[0]
        raise CorruptLog(f"{what} is not valid YAML: {first}", path=path) from err


def _check_events(text: str, path: Path | None, what: str) -> None:
    sizes: dict[str, int] = {}  # anchor -> expanded node count of the node it names
    frames: list[list[Any]] = []  # open collections: [anchor or None, nodes so far]
    total = 0
    documents = 0
    for event in YAML(typ="safe", pure=True).parse(text):
        if isinstance(event, DocumentStartEvent):
            documents += 1
            if documents > 1:
                raise CorruptLog(f"{what} holds more than one YAML document", path=path)
            continue
        if isinstance(event, AliasEvent):
            count = sizes.get(str(event.anchor))
            if count is None:
                raise CorruptLog(f"{what}: alias *{event.anchor} names no anchor", path=path)
        elif isinstance(event, ScalarEvent):
            if len(event.value) > MAX_SCALAR:
                raise CorruptLog(f"{what}: a scalar of {len(event.value)} characters; refusing more than "
                                 f"{MAX_SCALAR}", path=path)  # fmt: skip
            count = 1
            if event.anchor is not None:
                sizes[str(event.anchor)] = 1
        elif isinstance(event, CollectionStartEvent):
            frames.append([event.anchor, 1])
            if len(frames) > MAX_DEPTH:
                raise CorruptLog(f"{what} nests deeper than {MAX_DEPTH} levels", path=path)
            continue
        elif isinstance(event, CollectionEndEvent):
            anchor, count = frames.pop()
            if anchor is not None:
                sizes[str(anchor)] = count
        else:
            continue
        if frames:
            frames[-1][1] += count
        else:
            total += count
        if total > MAX_NODES or (frames and frames[-1][1] > MAX_NODES):
            raise CorruptLog(f"{what} expands to more than {MAX_NODES} nodes (nested aliases?); refusing it",
                             path=path)  # fmt: skip
