"""Unitree Go1: its model files (go1.xml, SOURCES.md) and its joint and leg names (``joints``)."""
