"""Which way to take a grasp first: the one from which the arm can follow the held object's next
moves (and its push) furthest, the next segment predicted from where the object lies now."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from foci_core.geometry.se3 import Pose
from foci_core.types import InteractionKind

from .episode import EpisodeState
from .pushing import PushGoal, goal_frame, push_path

# subtask index, the source's pose -> (relative trajectories, best first, and their target's
# pose), or why the target is not seen
Predict = Callable[[int, Pose], "tuple[list[Pose], Pose] | str"]
# subtask index, the source's world poses, the held object's grasp offset -> TCP waypoints
Waypoints = Callable[[int, Pose, Pose], Pose]


def reachable_first(
    episode: EpisodeState,
    index: int,
    ways: list[list[Pose]],
    seen: set[str],
    predict: Predict,
    waypoints: Waypoints,
    next_push: PushGoal | None,
    partial_push: bool,
) -> list[Pose] | None:
    """The grasp candidates of subtask `index` (each candidate's ways to take it, in turn),
    ordered by how much of the held object's next segment (and its push) the arm can follow
    from each, ties in their order. The next segment is predicted now, from where the object lies:
    open loop, the hand holds it there once grasped. None where it cannot be predicted, or
    the next segment is not the held object's: the order stands. `seen`: the objects whose
    clouds the policy has; `next_push`: the next subtask's push, if it pushes; `partial_push`:
    a push may stop short where the arm's reach ends (`execution.partial_push`)."""
    task, executor = episode.task, episode.executor
    name = task.subtasks[index].target
    following = task.subtasks[index + 1] if index + 1 < len(task.subtasks) else None
    if (
        following is None
        or following.kind == InteractionKind.GOI
        or following.source != name
        or name not in episode.estimates
        or following.target not in seen
    ):
        return None
    obj = episode.estimates[name]
    predicted = predict(index + 1, obj)
    if isinstance(predicted, str):
        return None
    trajectories, target_pose = predicted
    path = target_pose @ trajectories[0]  # the held object's poses, best mode
    path = Pose(path.matrix.reshape(-1, 4, 4))
    pushed = Pose.identity((0,))
    goal = next_push if following.moves else None
    frame = goal_frame(episode, following) if goal is not None else None
    if frame is not None and following.moves in episode.estimates:
        moved = episode.estimates[following.moves]
        # the held object keeps its offset to the pushed one
        pushed = push_path(moved, frame, goal) @ (moved.inv() @ path[len(path) - 1])

    partial = partial_push and len(pushed) > 0

    def followed(grasp: Pose) -> float:
        """How much of the next moves the arm can follow from this grasp: 1 for all of
        them; the share of the push followed where a push may stop short; else 0."""
        offset = obj.inv() @ Pose(grasp.matrix.reshape(-1, 4, 4)[-1])
        tcp = waypoints(index + 1, path, offset).matrix.reshape(-1, 4, 4)
        segment = len(tcp) - 1  # tracked waypoints before the push
        if len(pushed):
            tcp = np.concatenate([tcp, (pushed @ offset).matrix])
        robot = executor.embodiment.to_robot(Pose(tcp))
        q = executor.planner.inverse_kinematics(robot[0], executor.sim.qpos())
        if q is None:
            return 0.0
        result = executor.planner.track(q, Pose(robot.matrix[1:]), None, gripper_closed=True)
        if result.success:
            return 1.0
        return max(result.followed - segment, 0) / len(pushed) if partial else 0.0

    marks = [[round(followed(g), 3) for g in w] for w in ways]
    episode.info.setdefault("grasps_followed", {})[str(index)] = marks
    flat = [(m, g) for ms, w in zip(marks, ways) for m, g in zip(ms, w)]
    return [g for _, g in sorted(flat, key=lambda mg: -mg[0])]  # stable: ties keep their order
