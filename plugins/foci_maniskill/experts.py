"""Scripted experts, one per task, driven by privileged object state.

Each expert runs on a freshly reset `ManiSkillSimulator`, moves with `motion.Mover` and marks the
start of each subtask after a gripper event (the demo keeps an observation there). A failed
expert raises `ExpertFailure`; the demo then records `success=False`.
"""

from __future__ import annotations

from typing import Callable

import numpy as np

from foci_core.se3 import Pose

from .motion import ExpertFailure, Mover, best_box_axis, top_down_grasp, translated
from .articulated_experts import open_drawer, turn_tap



def _m(pose: Pose) -> np.ndarray:
    return np.asarray(pose.matrix, float)


def _grasp_and_lift(mv: Mover, grasp: np.ndarray, approach_height: float = 0.08,
                    lift: float = 0.1) -> None:
    mv.move_free(translated(grasp, [0, 0, approach_height]))
    mv.move(grasp, speed=0.12, settle=3)
    mv.gripper(True)
    mv.sim.mark_subtask_start()
    mv.move(translated(grasp, [0, 0, lift]), speed=0.15)


def _tcp_for_object(mv: Mover, obj_name: str, object_goal: np.ndarray) -> np.ndarray:
    """TCP pose that puts the held object at `object_goal`, given how it sits in the hand now."""
    t_src = _m(mv.sim.object_poses()[obj_name])
    t_ofs = np.linalg.inv(t_src) @ _m(mv.sim.tcp_pose())  # T_ofs = T_src^-1 T_tcp
    return object_goal @ t_ofs


def _cube_grasp(mv: Mover, name: str) -> np.ndarray:
    """Top-down grasp of a cube, closing across the pair of faces whose finger spots are clear
    of the other objects (open fingers reach ~5 cm either side); else the least wrist turn."""
    poses = mv.sim.object_poses()
    pose = _m(poses[name])
    others = [_m(p)[:2, 3] for n, p in poses.items() if n != name]
    x_ref = mv.commanded_tcp()[:3, 0]
    natural = best_box_axis(pose[:3, :3], np.cross(np.array([0.0, 0, -1]), x_ref))

    def clearance(axis: np.ndarray) -> float:
        spots = [pose[:2, 3] + sgn * 0.05 * axis[:2] for sgn in (1, -1)]
        return min((float(np.linalg.norm(s - o)) for s in spots for o in others), default=1.0)

    across = np.cross([0.0, 0, 1], natural)
    closing = natural if clearance(natural) >= 0.045 or clearance(natural) >= clearance(across) else across
    return top_down_grasp(pose[:3, 3], closing, x_ref)


def _yaw_aligned(held: np.ndarray, reference: np.ndarray) -> np.ndarray:
    """`held`'s rotation turned about z so that its faces are parallel to `reference`'s."""
    def yaw(r):
        return np.arctan2(r[1, 0], r[0, 0])
    d = (yaw(reference) - yaw(held) + np.pi / 4) % (np.pi / 2) - np.pi / 4
    c, s = np.cos(d), np.sin(d)
    rz = np.array([[c, -s, 0], [s, c, 0], [0, 0, 1.0]])
    return rz @ held[:3, :3]


def _place(mv: Mover, obj: str, goal_pos: np.ndarray, align_to: np.ndarray | None = None,
           drop: float = 0.003, hover: float = 0.06) -> None:
    def tcp_goal() -> np.ndarray:
        # From the object's pose in the hand now: it may have slipped or rolled since the grasp.
        held = _m(mv.sim.object_poses()[obj])
        goal = np.eye(4)
        goal[:3, :3] = held[:3, :3] if align_to is None else _yaw_aligned(held, align_to)
        goal[:3, 3] = goal_pos + [0, 0, drop]
        return _tcp_for_object(mv, obj, goal)

    mv.move_free(translated(tcp_goal(), [0, 0, hover]))
    mv.move(tcp_goal(), speed=0.08, settle=4)
    mv.gripper(False)
    mv.move(translated(mv.commanded_tcp(), [0, 0, 0.06]), speed=0.15)


def _cube_edge(env) -> float:
    """The cubes' edge (4 cm as shipped; other sizes under the object-scale perturbation)."""
    return 2.0 * float(env.cube_half_size[0])


def stack_cube(mv: Mover) -> None:
    _grasp_and_lift(mv, _cube_grasp(mv, "cube_a"))
    b = _m(mv.sim.object_poses()["cube_b"])
    _place(mv, "cube_a", b[:3, 3] + [0, 0, _cube_edge(mv.sim.env)], align_to=b)


def place_sphere(mv: Mover) -> None:
    sphere = _m(mv.sim.object_poses()["sphere"])
    x_ref = mv.commanded_tcp()[:3, 0]
    grasp = top_down_grasp(sphere[:3, 3], np.cross([0.0, 0, -1], x_ref), x_ref)
    _grasp_and_lift(mv, grasp)
    env = mv.sim.env
    bin_pos = _m(mv.sim.object_poses()["bin"])[:3, 3]
    # Sphere centre resting on the bin floor: the floor's top plus the radius.
    rest = bin_pos + [0, 0, float(env.radius) + float(env.block_half_size[0])]
    _place(mv, "sphere", rest, drop=0.002)


def stack_pyramid(mv: Mover) -> None:
    edge = _cube_edge(mv.sim.env)
    _grasp_and_lift(mv, _cube_grasp(mv, "cube_a"))
    poses = mv.sim.object_poses()
    a, b = _m(poses["cube_a"]), _m(poses["cube_b"])
    # B's face towards A, of those across the fingers' closing axis: opening the gripper then
    # cannot knock B away.
    closing = mv.commanded_tcp()[:3, 1]
    faces = [f for f in (b[:3, 0], b[:3, 1], -b[:3, 0], -b[:3, 1]) if abs(f @ closing) < 0.75]
    c_xy = _m(poses["cube_c"])[:2, 3]

    def score(f: np.ndarray) -> float:
        spot = b[:2, 3] + f[:2] * (edge + 0.002)
        blocked = np.linalg.norm(spot - c_xy) < 0.075  # the spot, or the fingers there, hit C
        return float(f @ (a[:3, 3] - b[:3, 3])) - (10.0 if blocked else 0.0)

    side = max(faces, key=score)
    a_goal = b[:3, 3] + side * (edge + 0.002)
    a_goal[2] = b[2, 3]
    _place(mv, "cube_a", a_goal, align_to=b)
    mv.sim.mark_subtask_start()
    _grasp_and_lift(mv, _cube_grasp(mv, "cube_c"), lift=0.12)
    poses = mv.sim.object_poses()
    a, b = _m(poses["cube_a"]), _m(poses["cube_b"])
    top = 0.5 * (a[:3, 3] + b[:3, 3]) + [0, 0, edge]
    _place(mv, "cube_c", top, align_to=b, hover=0.05)


def peg_insertion(mv: Mover) -> None:
    env = mv.sim.env
    half_len = float(env.peg_half_sizes[0, 0])
    peg = _m(mv.sim.object_poses()["peg"])
    # Grasp 4 cm behind the middle: near the centre of mass, yet the fingers stay clear of the
    # box when the head reaches the hole's centre (the box face is at the peg's middle then).
    # The TCP's x axis points to the tail, which keeps the wrist camera (on the hand's +x side)
    # away from the box.
    center = peg[:3, 3] - peg[:3, 0] * 0.04
    _grasp_and_lift(mv, top_down_grasp(center, peg[:3, 1], -peg[:3, 0]), lift=0.1)
    goal = _m(Pose.from_pos_quat(env.goal_pose.p[0].numpy(), env.goal_pose.q[0].numpy(), "wxyz"))
    back = np.eye(4)
    back[0, 3] = -(half_len + 0.015)  # peg head 1.5 cm in front of the hole's entry
    pre = goal @ back
    mv.move_free(_tcp_for_object(mv, "peg", pre))
    _servo(mv, "peg", pre, iterations=3)
    # Push in 5 mm steps, each corrected by the peg's measured pose: a lateral error of the
    # hole's 3 mm clearance jams the head on the rim, and the arm drifts by that much under
    # contact; correcting as it goes keeps the head centred.
    for x in np.arange(back[0, 3] + 0.005, 0.02 + 1e-9, 0.005):  # to 2 cm past the hole's centre
        step = np.eye(4)
        step[0, 3] = x
        _servo(mv, "peg", goal @ step, iterations=1)
    push = np.eye(4)
    push[0, 3] = 0.02  # the check needs the head >= -1.5 cm from the hole's centre
    _servo(mv, "peg", goal @ push, iterations=2)  # friction in the hole holds the peg back


def _servo(mv: Mover, obj: str, desired: np.ndarray, iterations: int = 3) -> None:
    """Correct the commanded TCP by the held object's pose error (absorbs slip and arm sag)."""
    for _ in range(iterations):
        actual = _m(mv.sim.object_poses()[obj])
        delta = desired @ np.linalg.inv(actual)
        mv.move(delta @ mv.commanded_tcp(), speed=0.04, settle=3)


def _shift_with_object(mv: Mover, obj: str, current: np.ndarray, desired: np.ndarray,
                       speed: float) -> None:
    """Move the commanded TCP by the motion that takes the held object from `current` to `desired`."""
    mv.move(desired @ np.linalg.inv(current) @ mv.commanded_tcp(), speed=speed, settle=5)

def _world_yaw(pose_m: np.ndarray, yaw: float) -> np.ndarray:
    """`pose_m`'s position with the rotation `yaw` about world z (objects lying flat)."""
    c, s_ = np.cos(yaw), np.sin(yaw)
    out = np.eye(4)
    out[:3, :3] = [[c, -s_, 0], [s_, c, 0], [0, 0, 1]]
    out[:3, 3] = pose_m[:3, 3]
    return out


def _tilted(grasp: np.ndarray, angle: float) -> np.ndarray:
    """`grasp` turned by `angle` about its closing (y) axis: the fingers still straddle the
    same faces, the hand leans so that the wrist stays nearer the robot."""
    c, s_ = np.cos(angle), np.sin(angle)
    turn = np.eye(4)
    turn[:3, :3] = [[c, 0, s_], [0, 1, 0], [-s_, 0, c]]
    return grasp @ turn


def _lean_for_reach(mv: Mover, top_down: np.ndarray, obj: np.ndarray, forward: np.ndarray,
                    object_goals: list[np.ndarray]) -> np.ndarray:
    """The grasp of the object now at pose `obj` that reaches every one of `object_goals` (poses
    the object must take while held): `top_down` itself, else `top_down` leaning the fingers
    towards the world direction `forward` as little as needed. Leaning keeps the wrist nearer the robot,
    which reaches further at table height. The grasp offset is known before grasping."""
    lean = 1.0 if top_down[:3, 0] @ forward > 0 else -1.0
    for angle in np.radians([0.0, 15.0, 30.0, 45.0]):
        grasp = _tilted(top_down, lean * angle)
        offset = np.linalg.inv(obj) @ grasp  # T_ofs: the TCP in the object frame
        if all(mv.planner.inverse_kinematics(Pose(g @ offset), mv.q) is not None for g in object_goals):
            return grasp
    return top_down  # nothing reaches: the expert will say where the motion failed


def pull_cube_tool(mv: Mover) -> None:
    env = mv.sim.env
    tool = _m(mv.sim.object_poses()["tool"])
    cube = _m(mv.sim.object_poses()["cube"])
    x_ref = mv.commanded_tcp()[:3, 0]
    half_hook, handle = float(env.hook_length) / 2, float(env.handle_length)
    # Tool frame: handle along +x from the origin, hook at the far end on the +y side.
    # Put the hook's inner face 1.5 cm beyond the cube, the cube inside the hook's width.
    # (The hook spans y in [0, 2 width]; the cube's centre goes at 1.2 widths, 6 cm as shipped.)
    hook_inner_x = handle - 2 * half_hook
    cube_half = float(env.cube_half_size)
    goal = np.eye(4)
    goal[:3, 3] = [cube[0, 3] + cube_half + 0.015 - hook_inner_x,
                   cube[1, 3] - 1.2 * float(env.width), float(env.height) / 2 + 0.004]
    above = translated(goal, [0, 0, 2 * cube_half + 0.005])  # the tool's bottom clears the cube
    pull = cube[0, 3] + 0.12  # towards the robot until the cube is well inside the success radius
    # Grasp the handle 5 cm along it (near enough to the centre of mass to hold it level),
    # leaning back if the hook must go beyond a top-down hand's reach.
    top_down = top_down_grasp((tool @ np.array([0.05, 0.0, 0.0, 1.0]))[:3], tool[:3, 1], x_ref)
    grasp = _lean_for_reach(mv, top_down, tool, tool[:3, 0],
                            [above, goal, translated(goal, [-pull, 0, 0])])
    _grasp_and_lift(mv, grasp, lift=0.08)
    mv.move_free(_tcp_for_object(mv, "tool", above))
    _servo(mv, "tool", above, iterations=2)  # the tool turns in the hand under its own weight
    _shift_with_object(mv, "tool", above, goal, speed=0.1)
    mv.move(translated(mv.commanded_tcp(), [-pull, 0, 0]), speed=0.12, settle=5)


def poke_cube(mv: Mover) -> None:
    env = mv.sim.env
    peg = _m(mv.sim.object_poses()["peg"])
    x_ref = mv.commanded_tcp()[:3, 0]
    half_len, half_width = float(env.peg_half_length), float(env.peg_half_width)
    # Grasp 8 cm towards the tail: the cube's goal can be near the arm's reach, and the
    # further back the hand holds the peg, the less far the TCP has to go.
    cube = _m(mv.sim.object_poses()["cube"])
    goal_xy = cube[:2, 3] + [0.05 + float(env.goal_radius), 0.0]
    # Peg along world x, head 3 cm behind the cube's back face, just above the table.
    start = _world_yaw(cube, 0.0)
    start[:3, 3] = [cube[0, 3] - float(env.cube_half_size) - 0.03 - half_len, cube[1, 3], half_width + 0.004]
    travel = goal_xy[0] - cube[0, 3] + 0.03
    top_down = top_down_grasp((peg @ np.array([-0.08, 0.0, 0.0, 1.0]))[:3], peg[:3, 1], x_ref)
    grasp = _lean_for_reach(mv, top_down, peg, peg[:3, 0],
                            [translated(start, [0, 0, 0.06]), start, translated(start, [travel, 0, 0])])
    _grasp_and_lift(mv, grasp, lift=0.06)
    mv.move_free(translated(_tcp_for_object(mv, "peg", start), [0, 0, 0.06]))
    mv.move(_tcp_for_object(mv, "peg", start), speed=0.1, settle=3)
    # Push along x: the flat head squares the cube up, then carries it to the goal's centre.
    mv.move(translated(mv.commanded_tcp(), [travel, 0, 0]), speed=0.08, settle=8)


def plug_charger(mv: Mover) -> None:
    env = mv.sim.env
    charger = _m(mv.sim.object_poses()["charger"])
    base_half = np.asarray(env._base_size, float)
    # Grasp the base's middle from above, a little high so the fingertips clear the table;
    # the TCP x axis points back from the plug, keeping the wrist camera away from the wall.
    centre = (charger @ np.array([-base_half[0], 0.0, 0.0, 1.0]))[:3] + [0, 0, 0.004]
    _grasp_and_lift(mv, top_down_grasp(centre, charger[:3, 1], -charger[:3, 0]), lift=0.1)
    goal = _m(Pose.from_pos_quat(env.goal_pose.p[0].numpy(), env.goal_pose.q[0].numpy(), "wxyz"))
    back = np.eye(4)
    back[0, 3] = -0.03  # pins 3 cm in front of the receptacle
    pre = goal @ back
    mv.move_free(_tcp_for_object(mv, "charger", pre))
    _servo(mv, "charger", pre, iterations=4)
    near = np.eye(4)
    near[0, 3] = -0.008  # pin tips at the slots' mouth
    _shift_with_object(mv, "charger", pre, goal @ near, speed=0.03)
    _servo(mv, "charger", goal @ near, iterations=3)
    _shift_with_object(mv, "charger", goal @ near, goal, speed=0.02)
    _servo(mv, "charger", goal, iterations=3)


EXPERTS: dict[str, Callable[[Mover], None]] = {
    "stack-cube": stack_cube,
    "place-sphere": place_sphere,
    "stack-pyramid": stack_pyramid,
    "peg-insertion": peg_insertion,
    "pull-cube-tool": pull_cube_tool,
    "poke-cube": poke_cube,
    "plug-charger": plug_charger,
    "open-drawer": open_drawer, "turn-tap": turn_tap,
}


def run_expert(sim, task_name: str, planner=None) -> bool:
    """Run the expert of `task_name` on `sim` (already reset) with `planner` (None: the default
    planner); False if it could not move."""
    expert = EXPERTS.get(task_name)
    if expert is None:
        from foci_core.errors import PluginError

        raise PluginError(f"no scripted expert for task '{task_name}'; experts: {', '.join(sorted(EXPERTS))}")
    try:
        expert(Mover(sim, planner))
    except ExpertFailure as exc:
        sim.expert_failure = str(exc)
        return False
    return True
