"""Closed loop: a subtask's target and the held object seen again, and how the waypoints still
to come change where one of them moved (`execution.closed_loop`)."""

from __future__ import annotations

from foci_core.geometry.se3 import Pose
from foci_core.geometry.symmetry import equivalent_nearest
from foci_core.types import GRIPPER, Observation

from .episode import EpisodeState
from .outcomes import Correction
from .samples import SampleBuilder
from .subtask_rules import held_object


def reground(
    episode: EpisodeState,
    builder: SampleBuilder,
    observation: Observation,
    clouds: dict,
    index: int,
    carry: bool = False,
    force: bool = False,
) -> Correction | None:
    """Closed loop: subtask `index`'s target and the held object seen again in `observation`.
    One that moved (beyond `execution.feedback`'s tolerance) takes its new pose, the held one
    a new grasp offset. Returns how the segment's TCP waypoints change with them, or None
    where nothing moved (`force`: the new estimates are taken all the same). `carry`: waypoints already
    predicted are carried into the new
    frames (mid-segment), so the new pose is taken as the one of its symmetric look-alikes
    nearest the old (a cube seen a quarter turn on has not turned)."""
    task, executor = episode.task, episode.executor
    subtask = task.subtasks[index]
    held = held_object(task, index)
    left, right, changed = Pose(), Pose(), False
    for name in dict.fromkeys((subtask.target, held)):
        if name is None or name == GRIPPER or name in task.markers:
            continue
        seen = builder.object_cloud(observation, name, episode.mesh(name))
        if seen is None:
            continue
        cloud, pose = seen
        tcp = executor.canonical_tcp()
        in_hand = name == held and episode.grasp_offset is not None
        believed = tcp @ episode.grasp_offset.inv() if in_hand else episode.estimates.get(name)
        moved = None if believed is None else episode.moved(name, believed, pose)
        if believed is not None and moved is None and not force:
            continue  # where the robot believed it: keep the estimate made with the better view
        if carry and believed is not None:
            pose = Pose.from_rt(
                equivalent_nearest(pose.rotation, believed.rotation, task.symmetries.get(name)), pose.translation
            )
            cloud = builder.cloud_in(observation, name, pose)
        clouds[name] = cloud
        episode.believe(name, pose, observation)
        if in_hand:
            offset = pose.inv() @ tcp
            right = right @ episode.grasp_offset.inv() @ offset
            episode.grasp_offset = offset
        elif believed is not None and name == subtask.target:
            left = pose @ believed.inv() @ left
        changed = True
        episode.info.setdefault("regrounded", []).append(
            {
                "subtask": index,
                "object": name,
                "step": observation.step,
                **({"moved_m": round(moved[0], 4), "turned_deg": round(moved[1], 2)} if moved else {}),
            }
        )
    if not changed:
        return None
    return Correction(left, right, episode.scene(index, subtask))
