"""TCP motions for the scripted experts, on the project's motion planner.

Free-space moves go through the recipe's planner (`fcl-rrt` by default: collision-free against
the table, the fixtures and the task objects, with the held object attached); contact-rich
straight-line moves (reach down, push, insert) solve the planner's IK at every control step so
the TCP follows the line at a chosen speed.

Every move starts from the arm's commanded joint target (not the measured state, which sags
under gravity and contact), so consecutive moves join without jumps.
"""

from __future__ import annotations

import numpy as np

from foci_core.geometry.se3 import Pose
from foci_core.parts.interfaces import MotionPlanner
from foci_core.types import GRIPPER, CollisionObject, JointTrajectory, PlanningScene

JOINT_LIMIT_MARGIN = 0.25  # rad a free move's goal configuration keeps from every joint limit


class ExpertFailure(RuntimeError):
    """The expert could not produce a motion (no IK on the path, no free path); the demo fails."""


def expert_planner(sim, name: str = "fcl-rrt", seed: int = 0) -> MotionPlanner:
    """A planner from the registry, set up for the simulator's robot and seeded per episode."""
    from foci_core.plugins.registry import get_registry

    planner = get_registry().build("planner", name, {"seed": int(seed)})
    planner.setup(sim.robot_description(), sim.dt, base_pose=sim.robot_base_pose())
    return planner


class Mover:
    """What a scripted expert moves the arm with, on the simulator it was given (`sim`, with its
    true state: `sim.object_poses()`, `sim.body_poses()`, `sim.env`, the ManiSkill env) and the
    recipe's expert planner (`planner`): `move` (a straight TCP line at a speed, IK at each
    control step), `move_free` (a collision-free path), `gripper`, `commanded_tcp`. Poses are
    4x4 world matrices. A move that cannot be made raises `ExpertFailure`: the demo fails."""

    def __init__(
        self,
        sim,
        planner: MotionPlanner | None = None,
        linear_speed: float = 0.25,
        angular_speed: float = 1.5,
        max_joint_step: float = 0.15,
    ):
        self.sim = sim
        self.planner = planner if planner is not None else expert_planner(sim)
        self.linear_speed = linear_speed
        self.angular_speed = angular_speed
        self.max_joint_step = max_joint_step  # rad per control step; more means an IK branch flip

    @property
    def q(self) -> np.ndarray:
        return self.sim.commanded_qpos()

    def commanded_tcp(self) -> np.ndarray:
        return np.asarray(self.planner.forward_kinematics(self.q).matrix, float)

    def move(self, goal: np.ndarray, speed: float | None = None, settle: int = 2, closed: bool | None = None) -> None:
        """Move the TCP along a straight line (slerp for rotation) to the 4x4 world pose `goal`."""
        closed = self.sim.gripper_closed() if closed is None else closed
        start = Pose(self.commanded_tcp())
        end = Pose(np.asarray(goal, float))
        dist, angle = start.distance(end)
        dt = self.sim.dt
        duration = max(float(dist) / (speed or self.linear_speed), float(angle) / self.angular_speed)
        n = max(2, int(np.ceil(duration / dt)))
        q = self.q
        path = []
        for t in np.linspace(0.0, 1.0, n + 1)[1:]:
            sol = self.planner.inverse_kinematics(start.interpolate(end, t), q)
            if sol is None:
                raise ExpertFailure(f"no IK solution on the path to {np.round(end.translation, 3)}")
            if np.max(np.abs(sol - q)) > self.max_joint_step:
                raise ExpertFailure("IK branch jump on the path")
            path.append(sol)
            q = sol
        path.extend([q] * settle)
        self.sim.execute(JointTrajectory(np.array(path), np.full(len(path), closed), dt))

    def _scene(self) -> PlanningScene:
        """The simulator's true scene; what the hand holds is attached to it."""
        objects = self.sim.collision_objects()
        held = None
        if self.sim.gripper_closed():
            held = next((n for n in self.sim.task_objects() if self.sim.is_grasping(n)), None)
        if held is None:
            return PlanningScene(obstacles=objects)
        obj = next(o for o in objects if o.name == held)
        attached = CollisionObject(held, self.sim.tcp_pose().inv() @ obj.pose, obj.mesh, obj.box_half_extents)
        return PlanningScene(
            obstacles=[o for o in objects if o.name != held], attached=attached, allowed_contacts={(GRIPPER, held)}
        )

    def move_free(self, goal: np.ndarray, settle: int = 2, closed: bool | None = None) -> None:
        """A collision-free joint-space path to the 4x4 TCP pose `goal`, for moves through free
        space, where the wrist may have to turn further than a Cartesian path allows.

        The goal configuration is the IK solution needing the least joint travel, of those
        seeded from here and from here with the wrist turned: an arbitrary solution can sit
        near a joint limit and leave no room for the straight moves that follow."""
        closed = self.sim.gripper_closed() if closed is None else closed
        q0, target = self.q, Pose(np.asarray(goal, float))
        seeds = [q0]
        for turn in (np.pi / 2, -np.pi / 2, np.pi, -np.pi):
            turned = q0.copy()
            turned[6] += turn
            seeds.append(turned)
        solutions = [q for q in (self.planner.inverse_kinematics(target, s) for s in seeds) if q is not None]
        scene = self._scene()
        result = None
        if solutions:
            lower, upper = self.sim.joint_limits()
            margin = [float(np.min(np.minimum(q - lower, upper - q))) for q in solutions]
            # a wrist parked at its limit leaves no room for the straight moves that follow
            roomy = [q for q, m in zip(solutions, margin) if m >= JOINT_LIMIT_MARGIN] or solutions
            q1 = min(roomy, key=lambda q: float(np.max(np.abs(q - q0))))
            result = self.planner.plan_to_joints(q0, q1, scene, gripper_closed=closed)
        if result is None or not result.success:  # that one collides: let the planner choose
            result = self.planner.plan_to_pose(q0, target, scene, gripper_closed=closed)
        if not result.success:
            raise ExpertFailure(
                f"no free path to {np.round(np.asarray(goal)[:3, 3], 3)}: "
                f"{result.failure.value} {result.message}".strip()
            )
        traj = result.trajectory
        positions = np.vstack([traj.positions, np.repeat(traj.positions[-1:], settle, 0)])
        self.sim.execute(JointTrajectory(positions, np.full(len(positions), closed), traj.dt))

    def gripper(self, closed: bool, steps: int | None = None) -> None:
        self.sim.set_gripper(closed, steps)


def top_down_grasp(center: np.ndarray, closing: np.ndarray, reference_x: np.ndarray) -> np.ndarray:
    """TCP pose at `center` approaching straight down, fingers closing along ±`closing`.

    Of the two signs of the closing axis, takes the one whose TCP x axis is nearer `reference_x`
    (the current TCP's), so the wrist turns as little as possible.
    """
    approach = np.array([0.0, 0.0, -1.0])
    closing = np.asarray(closing, float).copy()
    closing[2] = 0.0
    closing /= np.linalg.norm(closing)
    x = np.cross(closing, approach)
    if x @ reference_x < 0:
        closing, x = -closing, -x
    m = np.eye(4)
    m[:3, :3] = np.stack([x, closing, approach], axis=1)
    m[:3, 3] = center
    return m


def best_box_axis(rotation: np.ndarray, reference: np.ndarray) -> np.ndarray:
    """Of a box's horizontal face axes (±x, ±y of `rotation`), the one nearest `reference`."""
    axes = [rotation[:, 0], rotation[:, 1], -rotation[:, 0], -rotation[:, 1]]
    axes = [a for a in axes if abs(a[2]) < 0.5]
    return max(axes, key=lambda a: float(a @ reference))


def translated(pose: np.ndarray, offset) -> np.ndarray:
    """The 4x4 pose `pose` moved by the world vector `offset`, its rotation kept."""
    out = np.array(pose, float)
    out[:3, 3] += np.asarray(offset, float)
    return out
