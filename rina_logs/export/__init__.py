"""Exports: rerun .rrd timelines, plots."""
