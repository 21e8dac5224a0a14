"""One exception root for everything rina-logs raises about a user's data or setup.

Library code raises these; only the CLI prints them (``error: ...``, exit code 2).
Each message names the file, the field and the offending value where there is one, in the library's terms;
``parameter`` names the library argument (or setting) that changes the outcome, and the CLI maps it to its
option (``rina_logs.commands.error_line``).
"""

from __future__ import annotations

from pathlib import Path


class RinaLogsError(Exception):
    """Root of all errors rina-logs raises for bad input, bad configuration or bad models."""

    def __init__(self, message: str, *, path: str | Path | None = None, parameter: str | None = None) -> None:
        # a URL stays as given: Path() would fold its "//" ("s3://b/k" -> "s3:/b/k")
        self.path: Path | str | None = (
            None if path is None else path if isinstance(path, str) and "://" in path else Path(path)
        )
        self.detail = message
        self.parameter = parameter  # e.g. "adapt_s": the argument to change; the CLI says which option that is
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
    """Writing would overwrite an input or an existing output.

    ``replaceable`` says whether asking to overwrite (``overwrite=True``, the CLI's ``--force``) would allow the
    write; it is False where nothing may (an input file, a model folder that is its dataset folder).
    """

    def __init__(self, message: str = "output exists", *, path: str | Path | None = None,
                 replaceable: bool = True) -> None:  # fmt: skip
        super().__init__(message, path=path)
        self.replaceable = replaceable


class RobotModelMissing(ModelError):
    """A Run names a robot whose model file is not here and that is not the bundled one."""


class RinaLogsWarning(UserWarning):
    """Something the user should know about a result that is still valid (e.g. a stage skipped for lack of data)."""


class DamagedLogWarning(RinaLogsWarning):
    """A damaged log was read as far as it is readable (what was lost is in the message and the Run's notes)."""


# ImportError.path (a module's file) and RinaLogsError.path (a data file) differ in type: both stay None here
class MissingExtra(RinaLogsError, ImportError):  # type: ignore[misc]
    """A feature needs a package of an optional extra that is not installed (the message names the pip command).

    Also an :class:`ImportError`, so code that probes for an optional feature with ``except ImportError`` still works.
    """
