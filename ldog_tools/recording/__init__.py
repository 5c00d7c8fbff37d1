"""Bags: the MCAP/rosbag2 format, the recorder node, replay and the recorded-controller check."""
