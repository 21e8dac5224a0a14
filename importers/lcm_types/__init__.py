"""Bundled LCM type definitions (.lcm files) for the LCM importer and writer; see SOURCES.md."""
