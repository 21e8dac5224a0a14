"""rina-logs: quadruped field logs to residual dynamics, RINA compensation and diagnosis."""

__version__ = "0.1.0"
