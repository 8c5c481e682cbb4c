"""Gripper adapters (embodiments): the TCP offset and finger geometry of each gripper."""
