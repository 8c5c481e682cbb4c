"""Interaction-segment finders: PELT change points, fixed-length windows, whole subtasks."""
