"""Reading SAPIEN bodies through ManiSkill's wrappers: a pose, the render ids of an actor or link,
its physical component (whose collision shapes are its mesh)."""

from __future__ import annotations

from typing import Any

import numpy as np

from foci_core.geometry.se3 import Pose


def pose_of(raw: Any) -> Pose:
    raw = np.asarray(raw.cpu().numpy() if hasattr(raw, "cpu") else raw, dtype=float).reshape(-1, 7)[0]
    return Pose.from_pos_quat(raw[:3], raw[3:], order="wxyz")


def entity_ids(obj: Any) -> list[int]:
    """Per-scene render ids of a ManiSkill Actor or Link (segmentation labels)."""
    ids = []
    for o in obj._objs:
        entity = getattr(o, "entity", o)
        ids.append(int(entity.per_scene_id))
    return ids


def physx_component(obj: Any):
    o = obj._objs[0]
    if hasattr(o, "get_collision_shapes"):
        return o  # an articulation link component
    import sapien

    return o.find_component_by_type(sapien.physx.PhysxRigidBaseComponent)
