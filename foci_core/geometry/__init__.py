"""Rigid transforms, rotations and their symmetries, object frames, the canonical gripper, and the
relative motion of an interaction segment: the mathematics every part shares."""
