"""Suite-wide settings: batch verbs run in process unless a test asks for workers (no cluster per CLI call)."""

import os

os.environ.setdefault("RINA_LOGS_JOBS", "1")
