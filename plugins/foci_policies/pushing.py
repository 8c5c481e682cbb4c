"""Subtasks whose source moves another object without holding it (`SubtaskSpec.moves`).

The learned interaction relates the source to the moved object up to their contact, the way a
grasp's segment ends at the grasp: the demo is cut at the contact, the step after which the moved
object leaves its place. What follows the contact is carried out, not predicted: the source keeps
its contact offset to the object (as T_ofs keeps a held object in the hand) and moves it along the
demonstrated direction in the subtask's goal frame (`SubtaskSpec.goal`: a marker, or the robot's
base), level with the table, until it is as far along as it was in the demo. The source may
touch the table on the way: pushing tools run just above it.

    demo, goals = cut_at_contact(demo, task)     # training: segments end at the contact
    path = push_path(obj_pose, goal_pose, goals[i])  # acting: the object's poses to the goal
    carry_push(episode, i, subtask, scene, goals[i], partial)  # acting: the push itself
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Mapping
from dataclasses import dataclass

import numpy as np

from foci_core.errors import FociError
from foci_core.geometry.se3 import Pose
from foci_core.perception.markers import marker_estimate
from foci_core.types import ROBOT_BASE, Demo, EpisodeFailure, InteractionKind, PlanningScene, SubtaskSpec, TaskSpec

from .episode import EpisodeState
from .outcomes import StepOutcome

CONTACT_TOLERANCE = 0.005  # m: the object counts as moved once this far from its place at rest
MIN_PUSH = 0.005  # m: nearer the goal than this, there is nothing to push


@dataclass
class PushGoal:
    """Move the object along `direction` (a unit vector in the goal frame) until its coordinate
    along it is `reach` (m, in the goal frame)."""

    direction: np.ndarray
    reach: float

    def to_dict(self) -> dict:
        return {"direction": [round(float(x), 6) for x in self.direction], "reach": round(float(self.reach), 6)}

    @classmethod
    def from_dict(cls, data: Mapping) -> PushGoal:
        return cls(np.asarray(data["direction"], dtype=np.float64), float(data["reach"]))

    @classmethod
    def mean(cls, goals: list[PushGoal]) -> PushGoal:
        direction = np.mean([g.direction for g in goals], axis=0)
        return cls(direction / max(np.linalg.norm(direction), 1e-12), float(np.mean([g.reach for g in goals])))


def contact_step(poses: Pose, start: int, end: int, tolerance: float = CONTACT_TOLERANCE) -> int:
    """The last step in [start, end] at which the object is still within `tolerance` of where it
    was at `start`, across the table: after it, the object moves. Height is left out, since a
    pushed object slides on what it rests on: PullCubeTool drops its cube from 1.5 cm, and an
    estimated track that first saw it before it settled would otherwise count the settling
    (5-6 mm) as the tool's contact and leave the subtask no segment before it."""
    shift = poses.translation[start : end + 1, :2] - poses.translation[start, :2]
    moved = np.linalg.norm(shift, axis=1) > tolerance
    if not moved.any():
        return end
    return start + max(int(np.argmax(moved)) - 1, 0)


def demo_goal_frame(demo: Demo, task: TaskSpec, goal: str) -> Pose:
    """The goal frame as the robot knew it in the demo: its base, or a marker where first seen."""
    if goal == ROBOT_BASE:
        if "robot_base_pose" not in demo.meta:
            raise FociError(
                f"demo seed {demo.seed} of '{task.name}' does not record the robot's base pose; collect the demos again"
            )
        return Pose(np.asarray(demo.meta["robot_base_pose"], dtype=np.float64))
    if goal not in task.markers:
        raise FociError(f"task '{task.name}': goal '{goal}' must be '{ROBOT_BASE}' or one of its markers")
    for step in sorted(demo.observations):
        estimate = marker_estimate(demo.observations[step], goal)
        if estimate is not None:
            return estimate.pose
    raise FociError(f"demo seed {demo.seed} of '{task.name}': the camera never sees the goal '{goal}'")


def cut_at_contact(demo: Demo, task: TaskSpec) -> tuple[Demo, dict[int, PushGoal]]:
    """The demo with each pushing subtask ending at its contact, and what each push achieved."""
    ends = list(demo.subtask_ends)
    goals: dict[int, PushGoal] = {}
    for index, sub in enumerate(task.subtasks):
        if not sub.moves:
            continue
        track = demo.object_poses[sub.moves]
        start = int(ends[index - 1]) + 1 if index > 0 else 0
        end = int(ends[index])
        contact = contact_step(track, start, end)
        frame = demo_goal_frame(demo, task, sub.goal)
        begin = frame.inv().apply(track.translation[start][None])[0]
        final = frame.inv().apply(track.translation[demo.length - 1][None])[0]
        # pushed objects slide on what they rest on: the push runs level (an object dropped onto
        # the table after its first view would otherwise tilt the push into the table)
        up = frame.inv().rotation @ np.array([0.0, 0.0, 1.0])
        travel = (final - begin) - ((final - begin) @ up) * up
        if np.linalg.norm(travel) < MIN_PUSH:
            raise FociError(
                f"demo seed {demo.seed} of '{task.name}': '{sub.moves}' does not move in subtask "
                f"{index} ({sub.instruction}) as far as the demo's observations show"
            )
        direction = travel / np.linalg.norm(travel)
        goals[index] = PushGoal(direction, float(direction @ final))
        ends[index] = max(contact, start + 1)
    return dataclasses.replace(demo, subtask_ends=ends), goals


def push_path(
    obj: Pose, goal_frame: Pose, goal: PushGoal, step: float = 0.01, least: float = MIN_PUSH, beyond: float = 0.0
) -> Pose:
    """The object's poses from `obj` along the goal's direction to its reach (orientation kept),
    and `beyond` (m) further; empty where it is less than `least` (m) short of the reach."""
    here = float(goal.direction @ goal_frame.inv().apply(obj.translation[None])[0])
    length = goal.reach - here
    if length < least:
        return Pose.identity((0,))
    length += max(float(beyond), 0.0)
    world_dir = goal_frame.rotation @ goal.direction
    count = max(2, int(np.ceil(length / step)))
    mats = np.repeat(obj.matrix[None], count, axis=0)
    mats[:, :3, 3] += np.outer(np.linspace(length / count, length, count), world_dir)
    return Pose(mats)


def goal_frame(episode: EpisodeState, subtask: SubtaskSpec) -> Pose | None:
    """A pushing subtask's goal frame as the robot knows it now: its base, or a marker seen."""
    if subtask.goal == ROBOT_BASE:
        return episode.sim.robot_base_pose()
    return episode.estimates.get(subtask.goal)


def carry_push(
    episode: EpisodeState,
    index: int,
    subtask: SubtaskSpec,
    scene: PlanningScene,
    goal: PushGoal | None,
    partial: bool,
    see_moved: Callable[[], Pose | None] | None = None,
) -> StepOutcome:
    """From the contact the approach ended in, carry `subtask.moves` to its goal: the source
    keeps its offset to the object, which moves along the demonstrated direction in the goal
    frame to the demonstrated place. Then, where `see_moved` (the object as the camera sees it
    now) is given, what is left is pushed again from the object at rest, up to
    `execution.push_again` times, while it is over `execution.push_tolerance` short: the hand
    lags its command against the object's friction, so one stroke stops short, as a person's
    does."""
    sim, task = episode.sim, episode.task
    if goal is None:
        raise FociError(f"the checkpoint has no push for subtask {index} of task '{task.name}': train it again")
    frame = goal_frame(episode, subtask)
    if frame is None:
        return StepOutcome(False, EpisodeFailure.POSE_ESTIMATE, f"the goal '{subtask.goal}' is not visible")
    start = episode.estimates[subtask.moves]
    outcome, strokes, lag = StepOutcome(True), 0, 0.0
    moved: Pose | None = start
    settings = episode.settings
    while moved is not None and strokes <= (settings.push_again if see_moved is not None else 0):
        # a stroke again from rest goes on by what the hand lagged its command in the last one:
        # without it the hand only takes up its own lag, and the object stays put
        least = MIN_PUSH if strokes == 0 else settings.push_tolerance
        path = push_path(moved, frame, goal, least=least, beyond=lag)
        if len(path) == 0:
            break
        hand = episode.executor.canonical_tcp()
        source = hand if subtask.kind == InteractionKind.GOI else hand @ episode.grasp_offset.inv()
        contact = moved.inv() @ source  # the source in the moved object's frame, held from here
        tcp = path @ contact
        if subtask.kind != InteractionKind.GOI:
            tcp = tcp @ episode.grasp_offset
        outcome = episode.executor.track(tcp, scene, closed=sim.gripper_closed(), partial=partial)
        strokes += 1
        along = frame.rotation @ goal.direction
        lag = float((tcp.translation[-1] - episode.executor.canonical_tcp().translation) @ along)
        reached = len(path) if outcome.followed is None else outcome.followed
        if outcome.ok:
            episode.estimates[subtask.moves] = path[reached - 1]
        if strokes == 1:
            episode.info["pushed_m"] = round(float(np.linalg.norm(path.translation[-1] - start.translation)), 4)
            if outcome.followed is not None:  # cut short where the arm's reach ends
                episode.info["push_followed_m"] = round(
                    float(np.linalg.norm(path.translation[reached - 1] - start.translation)), 4
                )
        if not outcome.ok or outcome.followed is not None or see_moved is None:
            break
        moved = see_moved()
        if moved is not None:
            episode.estimates[subtask.moves] = moved
    if strokes > 1:
        episode.info["push_strokes"] = strokes
    return outcome


def push_direction(episode: EpisodeState, subtask: SubtaskSpec, goal: PushGoal | None) -> np.ndarray | None:
    """Where a pushing subtask will move its object (world, across the table), or None.
    A static goal for a push is its contact; it is approached along the push, from behind
    the contact, as a push starts: from above, a hook or peg would land on the object."""
    frame = None if goal is None or not subtask.moves else goal_frame(episode, subtask)
    if frame is None:
        return None
    direction = frame.rotation @ goal.direction
    direction[2] = 0.0
    norm = float(np.linalg.norm(direction))
    return direction / norm if norm > 1e-9 else None
