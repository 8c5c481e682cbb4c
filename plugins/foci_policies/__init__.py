"""Policies: Foci and the baselines (replay, keyframe-bc, goal-only)."""
