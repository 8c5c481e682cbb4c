"""The joint of a task object that is a link of an articulation (a drawer on its cabinet's slide,
a tap's lever on its hinge), read from the articulation as a user's URDF would give it: its kind,
its frames in the two links and its limits. Its current value is state, and is not read."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import replace
from typing import Any

import numpy as np

from foci_core.geometry.se3 import Pose
from foci_core.types import Joint

from .sapien_bodies import physx_component

_KINDS = {"prismatic": "prismatic", "revolute": "revolute", "revolute_unwrapped": "revolute"}


def _pose(sapien_pose: Any) -> Pose:
    return Pose(np.asarray(sapien_pose.to_transformation_matrix(), float))


def body_joint(name: str, bodies: dict[str, Any]) -> Joint | None:
    """The joint carrying task object `name` on another task object, in the two bodies' own
    frames; None for a free body, a fixed joint, or a parent that is no task object.
    `bodies` maps each task object to its ManiSkill actor or link."""
    link = physx_component(bodies[name])
    joint = getattr(link, "joint", None)
    kind = _KINDS.get(str(getattr(joint, "type", "")))
    if joint is None or kind is None or joint.parent_link is None:
        return None
    parents = [n for n, body in bodies.items() if n != name and physx_component(body) is joint.parent_link]
    if not parents:
        return None
    low, high = (float(v) for v in np.asarray(joint.limits, float).reshape(-1, 2)[0])
    return Joint(parents[0], kind, _pose(joint.pose_in_parent), _pose(joint.pose_in_child), (low, high))


def model_joint(name: str, bodies: dict[str, Any], model_frame: Callable[[str], Pose], scale: float) -> Joint | None:
    """`body_joint` for the models a policy is given: of bodies `scale` times their models'
    size, each model in its functional frame (`model_frame(object)`: that frame in the body's)."""
    joint = body_joint(name, bodies)
    if joint is None:
        return None
    joint = joint.scaled(1.0 / scale) if scale != 1.0 else joint
    return replace(
        joint,
        in_parent=model_frame(joint.parent).inv() @ joint.in_parent,
        in_child=model_frame(name).inv() @ joint.in_child,
    )
