"""Unitree Go1 model files (go1.xml, SOURCES.md)."""
