"""A joint of an articulated model, as its URDF gives it: how a link (a drawer, a tap's lever)
moves on its parent. Static model data, like a mesh; the joint's current value is state."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from foci_core.geometry.se3 import Pose, rotation_angle

JOINT_KINDS = ("prismatic", "revolute")
JOINT_RADIAN = 0.05  # m: a radian of turn weighs as this much offset where a joint's value is fitted


@dataclass(frozen=True)
class Joint:
    """How a jointed object moves on its parent: along (prismatic) or about (revolute) the x axis
    of the joint's frame, URDF- and SAPIEN-style. `in_parent` is that frame in the parent's model
    frame and `in_child` in the child's, each model as the simulator gives it (its functional
    frame, where the task declares one); `limits` (m or rad) bound the joint's value."""

    parent: str
    kind: str  # one of JOINT_KINDS
    in_parent: Pose
    in_child: Pose
    limits: tuple[float, float]

    def child_in_parent(self, value: float) -> Pose:
        """The child's model frame in the parent's at joint value `value`."""
        if self.kind == "prismatic":
            motion = Pose.from_rt(np.eye(3), np.array([float(value), 0.0, 0.0]))
        else:
            c, s = np.cos(value), np.sin(value)
            motion = Pose.from_rt(np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]]), np.zeros(3))
        return self.in_parent @ motion @ self.in_child.inv()

    def span(self) -> tuple[float, float]:
        """The joint's range, a revolute joint without limits (a crank's axle) taken once round."""
        low, high = self.limits
        if self.kind == "revolute" and not (np.isfinite(low) and np.isfinite(high)):
            return -float(np.pi), float(np.pi)
        return float(low), float(high)

    def nearest(self, child_in_parent: Pose, steps: int = 181) -> tuple[float, float, float]:
        """(value, metres, radians): the joint value that brings the child's frame nearest to
        `child_in_parent`, and how far its origin and its rotation stay from it (0 and 0 for a
        child on its joint). Nearest weighs a radian as JOINT_RADIAN metres."""
        low, high = self.span()

        def off(value: float) -> tuple[float, float]:
            delta = self.child_in_parent(value).inv() @ child_in_parent
            return float(np.linalg.norm(delta.translation)), float(rotation_angle(delta.rotation))

        def cost(value: float) -> float:
            metres, radians = off(value)
            return metres + JOINT_RADIAN * radians

        grid = np.linspace(low, high, steps)
        k = int(np.argmin([cost(v) for v in grid]))
        fine = np.linspace(grid[max(k - 1, 0)], grid[min(k + 1, steps - 1)], 41)
        value = float(fine[int(np.argmin([cost(v) for v in fine]))])
        return (value, *off(value))

    def scaled(self, factor: float) -> Joint:
        """The joint of the models scaled by `factor` about their own origins."""

        def grown(pose: Pose) -> Pose:
            return Pose.from_rt(pose.rotation, factor * np.asarray(pose.translation, float))

        limits = (self.limits[0] * factor, self.limits[1] * factor) if self.kind == "prismatic" else self.limits
        return replace(self, in_parent=grown(self.in_parent), in_child=grown(self.in_child), limits=limits)

    def to_dict(self) -> dict[str, Any]:
        return {
            "parent": self.parent,
            "kind": self.kind,
            "in_parent": np.asarray(self.in_parent.matrix, float).tolist(),
            "in_child": np.asarray(self.in_child.matrix, float).tolist(),
            "limits": [float(v) for v in self.limits],
        }

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> Joint:
        low, high = data["limits"]
        return cls(
            str(data["parent"]),
            str(data["kind"]),
            Pose(np.asarray(data["in_parent"], float)),
            Pose(np.asarray(data["in_child"], float)),
            (float(low), float(high)),
        )
