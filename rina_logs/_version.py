"""The package version, below every module (``rina_logs.__version__`` re-exports it)."""

__version__ = "0.1.0"
