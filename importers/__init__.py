"""Readers for field recordings (ROS1/ROS2 bags, MCAP, CSV) producing canonical Runs."""
