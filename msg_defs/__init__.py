"""Shared definitions of the ldog stack: the wire contract, resources and errors.

The ROS interface package ``ldog_msgs`` (``msg_defs/msg``) is built with CMake; this
Python package holds what every node imports so that names, order and QoS are
written down exactly once.
"""
