"""ManiSkill3 / SAPIEN simulator backend with the Franka Panda, and the `relational` task suite.

A plugin adding a task of its own builds it with `maniskill_task` (light: no SAPIEN import)."""

from .taskdef import ManiSkillTask, maniskill_task

__all__ = ["ManiSkillTask", "maniskill_task"]
