"""Bundled ROS message definitions (.msg) for presets whose logs may lack them."""
