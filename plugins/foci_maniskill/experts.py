"""Moves the scripted experts share, driven by privileged object state, and `run_expert`.

Each task's expert lives with its task (`foci_maniskill.tasks.<task>`, or a plugin's own module),
runs on a freshly reset `ManiSkillSimulator`, moves with `motion.Mover` and marks the start of
each subtask after a gripper event (the demo keeps an observation there). A failed expert raises
`ExpertFailure`; the demo then records `success=False`. Poses here are 4x4 world matrices.
"""

from __future__ import annotations

import numpy as np

from foci_core.geometry.se3 import Pose
from foci_core.types import TaskSpec

from . import EXPERT_HELPERS
from .motion import ExpertFailure, Mover, best_box_axis, top_down_grasp, translated
from .taskdef import runtime_of

# the public helpers (the package's list) and the few more the built-in tasks use
__all__ = [*EXPERT_HELPERS, "cube_edge", "run_expert", "turn_in_chords"]


def matrix(pose: Pose) -> np.ndarray:
    """A pose as its 4x4 matrix."""
    return np.asarray(pose.matrix, float)


def grasp_and_lift(mv: Mover, grasp: np.ndarray, approach_height: float = 0.08, lift: float = 0.1) -> None:
    """A free move to `approach_height` above the 4x4 TCP pose `grasp`, straight down to it, close
    the gripper (the next subtask starts here) and lift `lift` straight up."""
    mv.move_free(translated(grasp, [0, 0, approach_height]))
    mv.move(grasp, speed=0.12, settle=3)
    mv.gripper(True)
    mv.sim.mark_subtask_start()
    mv.move(translated(grasp, [0, 0, lift]), speed=0.15)


def tcp_for_object(mv: Mover, obj_name: str, object_goal: np.ndarray) -> np.ndarray:
    """TCP pose that puts the held object at `object_goal`, given how it sits in the hand now."""
    t_src = matrix(mv.sim.body_poses()[obj_name])
    t_ofs = np.linalg.inv(t_src) @ matrix(mv.sim.tcp_pose())  # T_ofs = T_src^-1 T_tcp
    return object_goal @ t_ofs


def cube_grasp(mv: Mover, name: str) -> np.ndarray:
    """Top-down grasp of a cube, closing across the pair of faces whose finger spots are clear
    of the other objects (open fingers reach ~5 cm either side); else the least wrist turn."""
    poses = mv.sim.body_poses()
    pose = matrix(poses[name])
    others = [matrix(p)[:2, 3] for n, p in poses.items() if n != name]
    x_ref = mv.commanded_tcp()[:3, 0]
    natural = best_box_axis(pose[:3, :3], np.cross(np.array([0.0, 0, -1]), x_ref))

    def clearance(axis: np.ndarray) -> float:
        spots = [pose[:2, 3] + sgn * 0.05 * axis[:2] for sgn in (1, -1)]
        return min((float(np.linalg.norm(s - o)) for s in spots for o in others), default=1.0)

    across = np.cross([0.0, 0, 1], natural)
    closing = natural if clearance(natural) >= 0.045 or clearance(natural) >= clearance(across) else across
    return top_down_grasp(pose[:3, 3], closing, x_ref)


def yaw_aligned(held: np.ndarray, reference: np.ndarray) -> np.ndarray:
    """`held`'s rotation turned about z so that its faces are parallel to `reference`'s."""

    def yaw(r):
        return np.arctan2(r[1, 0], r[0, 0])

    d = (yaw(reference) - yaw(held) + np.pi / 4) % (np.pi / 2) - np.pi / 4
    c, s = np.cos(d), np.sin(d)
    rz = np.array([[c, -s, 0], [s, c, 0], [0, 0, 1.0]])
    return rz @ held[:3, :3]


def place(
    mv: Mover,
    obj: str,
    goal_pos: np.ndarray,
    align_to: np.ndarray | None = None,
    drop: float = 0.003,
    hover: float = 0.06,
) -> None:
    """Put the held object `obj` with its origin `drop` above `goal_pos` (world xyz), its rotation
    as held (or turned about z to be square with the rotation `align_to`): a free move to `hover`
    above, straight down, open the gripper and lift the hand 6 cm."""

    def tcp_goal() -> np.ndarray:
        # From the object's pose in the hand now: it may have slipped or rolled since the grasp.
        held = matrix(mv.sim.body_poses()[obj])
        goal = np.eye(4)
        goal[:3, :3] = held[:3, :3] if align_to is None else yaw_aligned(held, align_to)
        goal[:3, 3] = goal_pos + [0, 0, drop]
        return tcp_for_object(mv, obj, goal)

    mv.move_free(translated(tcp_goal(), [0, 0, hover]))
    mv.move(tcp_goal(), speed=0.08, settle=4)
    mv.gripper(False)
    mv.move(translated(mv.commanded_tcp(), [0, 0, 0.06]), speed=0.15)


def cube_edge(env) -> float:
    """The cubes' edge (4 cm as shipped; other sizes under the object-scale perturbation)."""
    return 2.0 * float(env.cube_half_size[0])


def servo(mv: Mover, obj: str, desired: np.ndarray, iterations: int = 3) -> None:
    """Correct the commanded TCP by the held object's pose error (absorbs slip and arm sag)."""
    for _ in range(iterations):
        actual = matrix(mv.sim.body_poses()[obj])
        delta = desired @ np.linalg.inv(actual)
        mv.move(delta @ mv.commanded_tcp(), speed=0.04, settle=3)


def shift_with_object(mv: Mover, obj: str, current: np.ndarray, desired: np.ndarray, speed: float) -> None:
    """Move the commanded TCP by the motion that takes the held object from `current` to `desired`."""
    mv.move(desired @ np.linalg.inv(current) @ mv.commanded_tcp(), speed=speed, settle=5)


def world_yaw(pose_m: np.ndarray, yaw: float) -> np.ndarray:
    """`pose_m`'s position with the rotation `yaw` about world z (objects lying flat)."""
    c, s_ = np.cos(yaw), np.sin(yaw)
    out = np.eye(4)
    out[:3, :3] = [[c, -s_, 0], [s_, c, 0], [0, 0, 1]]
    out[:3, 3] = pose_m[:3, 3]
    return out


def tilted(grasp: np.ndarray, angle: float) -> np.ndarray:
    """`grasp` turned by `angle` about its closing (y) axis: the fingers still straddle the
    same faces, the hand leans so that the wrist stays nearer the robot."""
    c, s_ = np.cos(angle), np.sin(angle)
    turn = np.eye(4)
    turn[:3, :3] = [[c, 0, s_], [0, 1, 0], [-s_, 0, c]]
    return grasp @ turn


def lean_for_reach(
    mv: Mover, top_down: np.ndarray, obj: np.ndarray, forward: np.ndarray, object_goals: list[np.ndarray]
) -> np.ndarray:
    """The grasp of the object now at pose `obj` that reaches every one of `object_goals` (poses
    the object must take while held): `top_down` itself, else `top_down` leaning the fingers
    towards the world direction `forward` as little as needed. Leaning keeps the wrist nearer the robot,
    which reaches further at table height. The grasp offset is known before grasping."""
    lean = 1.0 if top_down[:3, 0] @ forward > 0 else -1.0
    for angle in np.radians([0.0, 15.0, 30.0, 45.0]):
        grasp = tilted(top_down, lean * angle)
        offset = np.linalg.inv(obj) @ grasp  # T_ofs: the TCP in the object frame
        if all(mv.planner.inverse_kinematics(Pose(g @ offset), mv.q) is not None for g in object_goals):
            return grasp
    return top_down  # nothing reaches: the expert will say where the motion failed


def reach_down_and_close(mv: Mover, grasp: np.ndarray, approach_height: float = 0.07) -> None:
    """As `grasp_and_lift` without the lift: for an object that must not leave its place (a
    drawer's handle, a tap's lever)."""
    mv.move_free(translated(grasp, [0, 0, approach_height]))
    mv.move(grasp, speed=0.1, settle=3)
    mv.gripper(True)
    mv.sim.mark_subtask_start()


def release_and_lift(mv: Mover, lift: float = 0.06) -> None:
    """Open the gripper and move the hand `lift` straight up."""
    mv.gripper(False)
    mv.move(translated(mv.commanded_tcp(), [0, 0, lift]), speed=0.12)


def turn_in_chords(mv: Mover, tcp_at, angle: float, arc_step: float) -> None:
    """Turn a grasped handle about its joint by `angle` (rad) as straight chords of at most
    `arc_step` each, slowly for the joint's damping (`tcp_at(a)`: the TCP turned by `a`), then let
    the handle catch up with the hand and release it."""
    steps = int(np.ceil(angle / arc_step))
    for k in range(1, steps + 1):
        mv.move(tcp_at(angle * k / steps), speed=0.08, settle=0)
    mv.move(mv.commanded_tcp(), settle=4)
    release_and_lift(mv)


def run_expert(sim, task: TaskSpec, planner=None) -> bool:
    """Run the scripted expert of `task` (its runtime's) on `sim`, already reset, with `planner`
    (None: the default planner); False if it could not move."""
    expert = runtime_of(task).load_expert(task.name)
    try:
        expert(Mover(sim, planner))
    except ExpertFailure as exc:
        sim.expert_failure = str(exc)
        return False
    return True
