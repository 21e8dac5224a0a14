"""One exception root for everything rina-logs raises about a user's data or setup.

Library code raises these; only the CLI prints them (``error: ...``, exit code 2).
Each message names the file, the field and the offending value where there is one.
"""

from __future__ import annotations

from pathlib import Path


class RinaLogsError(Exception):
    """Root of all errors rina-logs raises for bad input, bad configuration or bad models."""

    def __init__(self, message: str, *, path: str | Path | None = None) -> None:
        self.path = None if path is None else Path(path)
        self.detail = message
        super().__init__(f"{self.path}: {message}" if self.path is not None else message)


class UnsupportedFormat(RinaLogsError):
    """The file is not a log format rina-logs can read (or the extension lies)."""


class CorruptLog(RinaLogsError):
    """The file claims a supported format but cannot be decoded."""


class MissingTopic(RinaLogsError):
    """A topic the preset or topic map needs is absent from the log."""


class MissingField(RinaLogsError):
    """A message, column or joint the preset needs is absent."""


class SchemaError(RinaLogsError):
    """A Run violates the canonical schema (time, joints, finite values, units)."""


class ModelError(RinaLogsError):
    """A robot model or trained model cannot be loaded or does not fit the data."""


class ConfigError(RinaLogsError):
    """A configuration value (CLI option, TOML, scenario) is invalid."""


class OutputExists(RinaLogsError):
    """Writing would overwrite an input or an existing output."""
