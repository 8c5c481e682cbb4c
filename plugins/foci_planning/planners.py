"""The `fcl-rrt` and `straight` motion planners.

Both solve IK with `RobotKinematics` (any robot a `RobotDescription` names; ManiSkill's Panda by
default), track Cartesian waypoints the same way and time-parameterise with TOPP-RA; `fcl-rrt`
adds python-fcl collision checking and RRT-Connect. Every query ends in a `PlanResult`: success
with a trajectory at the controller's rate, or a typed `PlanFailure`.

Poses are world-frame poses of the robot's own TCP frame (`panda_hand_tcp`, Fetch's
`gripper_link`); the caller maps canonical TCP goals through `Embodiment.to_robot` first, and
`set_embodiment` makes `fcl-rrt` check a mounted gripper's geometry. Randomness (IK restarts, RRT
samples) comes from one Generator seeded by `config.seed`, so a planner built with the same seed
and asked the same queries in the same order returns the same trajectories; `begin_episode(seed)`
restarts it from (config.seed, seed), so an episode's plans do not depend on the episodes before.
"""

from __future__ import annotations

import functools
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

from foci_core.errors import FociError, PluginError
from foci_core.geometry.se3 import Pose
from foci_core.parts.interfaces import Embodiment, MotionPlanner
from foci_core.robot.descriptions import panda_description
from foci_core.robot.kinematics import RobotKinematics
from foci_core.running import stopwatch
from foci_core.types import JointTrajectory, PlanFailure, PlanningScene, PlanResult, RobotDescription

from .config import FclRrtConfig, KinematicsConfig, StraightConfig
from .timing import stop_at_corners_retime, toppra_retime

LIMIT_SLACK = 1e-3  # simulators report joints a hair past their limits


def _panda_with(files: dict) -> RobotDescription:
    unknown = set(files) - {"urdf", "srdf"}
    if unknown:
        raise PluginError(f"robot files may name 'urdf' and 'srdf', not {sorted(unknown)}")
    d = panda_description()
    return replace(d, **{k: Path(v) for k, v in files.items()})


def typed_outcome(method):
    """Malformed inputs (a scene object without geometry, a batch where one pose is expected)
    come back as an INVALID_INPUT failure, so policies count them as planning failures."""

    @functools.wraps(method)
    def wrapper(self, *args, **kwargs) -> PlanResult:
        t0 = time.perf_counter()
        try:
            with stopwatch.part("planning"):
                return method(self, *args, **kwargs)
        except (FociError, ValueError) as exc:
            return PlanResult.fail(PlanFailure.INVALID_INPUT, f"{type(exc).__name__}: {exc}", time.perf_counter() - t0)

    return wrapper


class _KinematicPlanner(MotionPlanner):
    config_class = KinematicsConfig

    def __init__(self, config: KinematicsConfig | None = None):
        super().__init__(config)
        self.kin: RobotKinematics | None = None
        self.robot: RobotDescription | None = None
        self.dt = 0.05
        self.rng = np.random.default_rng(self.config.seed)

    def begin_episode(self, seed: int) -> None:
        self.rng = np.random.default_rng([self.config.seed, int(seed)])

    # ------------------------------------------------------------------ set-up
    def setup(
        self, robot: RobotDescription | dict[str, Path] | None = None, dt: float = 0.05, base_pose: Pose | None = None
    ) -> None:
        """Load the robot: a `RobotDescription`, or ManiSkill's Panda (None, or a dict that
        replaces its "urdf" / "srdf" files)."""
        description = robot if isinstance(robot, RobotDescription) else _panda_with(robot or {})
        if dt <= 0:
            raise PluginError(f"planner time step must be > 0 s, got dt={dt}")
        if self.config.finger_opening is not None and description.finger_joints:
            description = description.with_joint_positions(
                {j: self.config.finger_opening for j in description.finger_joints}
            )
        self.robot = description
        self.dt = float(dt)
        self.kin = RobotKinematics(description, base_pose=base_pose)

    def _kin(self) -> RobotKinematics:
        if self.kin is None:
            self.setup()
        return self.kin

    def forward_kinematics(self, q: np.ndarray) -> Pose:
        return self._kin().fk(q)

    @stopwatch.timed("planning")
    def inverse_kinematics(self, pose: Pose, seed: np.ndarray) -> np.ndarray | None:
        c = self.config
        return self._kin().ik(
            pose,
            seed,
            restarts=c.ik_restarts,
            pos_tol=c.ik_position_tolerance,
            rot_tol=c.ik_rotation_tolerance,
            rng=self.rng,
        )

    # ------------------------------------------------------------------ helpers
    def _start(self, start: np.ndarray) -> np.ndarray | str:
        """The start clipped into the limits, or a message saying why it is unusable."""
        kin = self._kin()
        q = np.asarray(start, dtype=np.float64).reshape(-1)
        if q.shape != (kin.arm_dof,) or not np.all(np.isfinite(q)):
            return f"start must be {kin.arm_dof} finite joint positions, got {np.asarray(start).shape}"
        if np.any(q < kin.lower - LIMIT_SLACK) or np.any(q > kin.upper + LIMIT_SLACK):
            bad = int(np.argmax((q < kin.lower - LIMIT_SLACK) | (q > kin.upper + LIMIT_SLACK)))
            return (
                f"start joint {kin.joint_names[bad]}={q[bad]:.4f} is outside "
                f"[{kin.lower[bad]:.4f}, {kin.upper[bad]:.4f}]"
            )
        return np.clip(q, kin.lower, kin.upper)

    def _limits(self, tracking: bool = False) -> tuple[np.ndarray, np.ndarray]:
        kin, c = self._kin(), self.config
        v = c.tracking_velocity_scale if tracking else c.velocity_scale
        return kin.velocity_limits * v, kin.acceleration_limits * c.acceleration_scale

    def _retime(self, path: np.ndarray, path_ok=None, tracking: bool = False) -> np.ndarray:
        """TOPP-RA samples; the exact stop-at-corners profile where those fail `path_ok`."""
        vmax, amax = self._limits(tracking)
        exact = stop_at_corners_retime(path, vmax, amax, self.dt)
        try:
            samples = toppra_retime(path, vmax, amax, self.dt)
        except (ValueError, np.linalg.LinAlgError, RuntimeError):
            samples = None
        # the exact profile bounds the duration: a slower TOPP-RA result is a numerical failure
        if (
            samples is not None
            and len(samples) <= len(exact)
            and np.all(np.isfinite(samples))
            and (path_ok is None or path_ok(samples))
        ):
            return samples
        return exact

    def _trajectory(self, samples: np.ndarray, gripper_closed: bool) -> JointTrajectory:
        samples = np.asarray(samples, dtype=np.float64)
        hold = np.repeat(samples[-1:], self.config.hold_steps, axis=0)
        positions = np.concatenate([samples, hold])
        return JointTrajectory(positions, np.full(len(positions), bool(gripper_closed)), self.dt)

    def cartesian_samples(self, start_tcp: Pose, waypoints: Pose) -> Pose:
        """TCP poses from `start_tcp` through `waypoints`, interpolated in SE(3) (linear
        translation, slerp rotation) finely enough for the tracking step limits."""
        return self._samples(start_tcp, waypoints)[0]

    def _samples(self, start_tcp: Pose, waypoints: Pose) -> tuple[Pose, np.ndarray]:
        """`cartesian_samples`, and the index of the sample at which each waypoint is reached."""
        c = self.config
        anchors = [start_tcp] + [waypoints[i] for i in range(len(waypoints))]
        out, ends = [start_tcp.matrix], []
        for a, b in zip(anchors[:-1], anchors[1:]):
            dpos, dang = a.distance(b)
            n = int(
                max(1, np.ceil(float(dpos) / c.tracking_position_step), np.ceil(float(dang) / c.tracking_rotation_step))
            )
            out.extend(a.interpolate(b, np.array(k / n)).matrix for k in range(1, n + 1))
            ends.append(len(out) - 1)
        return Pose(np.stack(out)), np.asarray(ends)

    def _track_joints(
        self, start: np.ndarray, waypoints: Pose
    ) -> tuple[np.ndarray | None, PlanResult | None, np.ndarray]:
        """IK along the interpolated waypoints, each seeded by the previous solution. Also the
        sample index at which each waypoint is reached (`_followed`)."""
        kin, c = self._kin(), self.config
        if waypoints.shape == ():
            waypoints = Pose(waypoints.matrix[None])
        if len(waypoints.shape) != 1 or len(waypoints) == 0:
            return (
                None,
                PlanResult.fail(
                    PlanFailure.INVALID_INPUT, f"waypoints must be a 1-D batch of poses, got {waypoints.shape}"
                ),
                np.zeros(0),
            )
        poses, ends = self._samples(kin.fk(start), waypoints)
        qs = [start]
        for k in range(1, len(poses)):
            q = kin.ik(poses[k], qs[-1], restarts=0, pos_tol=c.ik_position_tolerance, rot_tol=c.ik_rotation_tolerance)
            why = ""
            if q is None:
                # the seeded solve failed: a joint at its limit says the path leaves the arm's
                # workspace in this configuration (the Fetch's elbow on a pull towards its body)
                why = _at_limits(kin, qs[-1])
                q = kin.ik(
                    poses[k],
                    qs[-1],
                    restarts=c.ik_restarts,
                    pos_tol=c.ik_position_tolerance,
                    rot_tol=c.ik_rotation_tolerance,
                    rng=self.rng,
                )
                if q is None:
                    return (
                        None,
                        PlanResult.fail(
                            PlanFailure.NO_IK,
                            f"tracking sample {k}/{len(poses) - 1} has no IK solution{why}",
                            followed=_followed(ends, k),
                        ),
                        ends,
                    )
            jump = float(np.max(np.abs(q - qs[-1])))
            if jump > c.max_joint_jump:
                return (
                    None,
                    PlanResult.fail(
                        PlanFailure.TRACKING_DISCONTINUITY,
                        f"joint jump of {jump:.3f} rad at tracking sample {k}/{len(poses) - 1} "
                        f"(limit max_joint_jump={c.max_joint_jump}){why}",
                        followed=_followed(ends, k),
                    ),
                    ends,
                )
            qs.append(q)
        return np.asarray(qs), None, ends


def _followed(ends: np.ndarray, sample: int) -> int:
    """How many waypoints are reached (their samples `ends`) before tracking sample `sample`."""
    return int(np.count_nonzero(ends < sample))


def _at_limits(kin, q: np.ndarray, within: float = 0.02) -> str:
    """'; <joint> at its limit (<value> rad)' for each arm joint within `within` rad of a limit."""
    names = [kin.joint_names[i] for i in range(len(q)) if min(q[i] - kin.lower[i], kin.upper[i] - q[i]) < within]
    return "".join(f"; {n} at its limit ({q[kin.joint_names.index(n)]:.3f} rad)" for n in names)


class StraightPlanner(_KinematicPlanner):
    """Joint-space straight line to an IK solution; no collision checking (a baseline)."""

    config_class = StraightConfig

    @typed_outcome
    def plan_to_joints(
        self, start: np.ndarray, goal: np.ndarray, scene: PlanningScene | None = None, gripper_closed: bool = False
    ) -> PlanResult:
        t0 = time.perf_counter()
        q0 = self._start(start)
        if isinstance(q0, str):
            return PlanResult.fail(PlanFailure.INVALID_INPUT, q0, time.perf_counter() - t0)
        q_goal = np.asarray(goal, dtype=np.float64).reshape(-1)
        if q_goal.shape != q0.shape or not self._kin().within_limits(q_goal, LIMIT_SLACK):
            return PlanResult.fail(
                PlanFailure.INVALID_INPUT,
                f"joint goal {np.round(q_goal, 4).tolist()} is not {q0.size} positions within the joint limits",
                time.perf_counter() - t0,
            )
        samples = self._retime(np.stack([q0, np.clip(q_goal, self.kin.lower, self.kin.upper)]))
        return PlanResult(True, self._trajectory(samples, gripper_closed), None, "", time.perf_counter() - t0)

    @typed_outcome
    def plan_to_pose(
        self, start: np.ndarray, goal: Pose, scene: PlanningScene | None = None, gripper_closed: bool = False
    ) -> PlanResult:
        t0 = time.perf_counter()
        q0 = self._start(start)
        if isinstance(q0, str):
            return PlanResult.fail(PlanFailure.INVALID_INPUT, q0, time.perf_counter() - t0)
        q_goal = self.inverse_kinematics(goal, q0)
        if q_goal is None:
            return PlanResult.fail(PlanFailure.NO_IK, f"no IK solution for the goal {goal}", time.perf_counter() - t0)
        result = self.plan_to_joints(q0, q_goal, scene, gripper_closed)
        result.planning_time = time.perf_counter() - t0
        return result

    @typed_outcome
    def track(
        self, start: np.ndarray, waypoints: Pose, scene: PlanningScene | None = None, gripper_closed: bool = False
    ) -> PlanResult:
        t0 = time.perf_counter()
        q0 = self._start(start)
        if isinstance(q0, str):
            return PlanResult.fail(PlanFailure.INVALID_INPUT, q0, time.perf_counter() - t0)
        qs, failure, _ = self._track_joints(q0, waypoints)
        if failure is not None:
            failure.planning_time = time.perf_counter() - t0
            return failure
        return PlanResult(
            True, self._trajectory(self._retime(qs, tracking=True), gripper_closed), None, "", time.perf_counter() - t0
        )


class FclRrtPlanner(_KinematicPlanner):
    """RRT-Connect in joint space with python-fcl collision checks, shortcuts and TOPP-RA."""

    config_class = FclRrtConfig

    def __init__(self, config: FclRrtConfig | None = None):
        super().__init__(config)
        if self.config.embodiment != "panda":  # the robot's own hand needs no part; another, said now if missing
            from foci_core.plugins.registry import get_registry

            get_registry().resolve("embodiment", self.config.embodiment)
        self.collision_model = None
        self._embodiment: Embodiment | None = None
        self.last_stats: dict[str, float] = {}

    def setup(
        self, robot: RobotDescription | dict[str, Path] | None = None, dt: float = 0.05, base_pose: Pose | None = None
    ) -> None:
        from .collision import RobotCollisionModel

        super().setup(robot, dt, base_pose)
        self.collision_model = RobotCollisionModel(self.kin, self.robot.srdf, padding=self.config.padding)
        if self._embodiment is None and self.config.embodiment != "panda":
            from foci_core.plugins.registry import get_registry

            self._embodiment = get_registry().build("embodiment", self.config.embodiment, {})
        if self._embodiment is not None:
            self.set_embodiment(self._embodiment)

    def set_embodiment(self, embodiment: Embodiment | None) -> None:
        """Collision-check this gripper's geometry instead of the robot's own hand (None, or an
        embodiment without finger geometry: the robot's own)."""
        self._embodiment = embodiment
        if self.collision_model is None:
            return
        shapes = embodiment.finger_geometry() if embodiment is not None else []
        if shapes:
            self.collision_model.set_gripper_geometry(shapes, embodiment.tcp_offset)
        else:
            self.collision_model.set_gripper_geometry(None)

    def checker(self, scene: PlanningScene | None, padded: bool = True):
        """A collision checker for `scene`; `padded` grows the robot by `config.padding`."""
        from .collision import CollisionChecker

        self._kin()
        if self.collision_model is None:
            self.setup()
        return CollisionChecker(
            self.collision_model, scene or PlanningScene(), mesh_mode=self.config.mesh_mode, padded=padded
        )

    def _start_contacts(self, checker, q0: np.ndarray) -> list[tuple[str, str]]:
        """Contacts at the start that make planning impossible (see `contact_escape`)."""
        return checker.relax_endpoint(q0, self.config.contact_escape, leave_contacts=True)

    def _goal_contacts(self, checker, q: np.ndarray) -> list[tuple[str, str]]:
        return checker.relax_endpoint(q, self.config.contact_escape, leave_contacts=False)

    def _finish(self, path: np.ndarray, checker, gripper_closed: bool, t0: float, tracking: bool = False) -> PlanResult:
        res = self.config.collision_resolution
        samples = self._retime(path, lambda s: checker.path_free(s, res), tracking)
        if not checker.path_free(samples, res):  # only the exact profile is left: re-verify
            hit = checker.first_collision(samples, res)
            return PlanResult.fail(
                PlanFailure.PATH_IN_COLLISION,
                f"time-parameterised path collides: {hit[1] if hit else '?'}",
                time.perf_counter() - t0,
            )
        return PlanResult(True, self._trajectory(samples, gripper_closed), None, "", time.perf_counter() - t0)

    @typed_outcome
    def plan_to_joints(
        self,
        start: np.ndarray,
        goal: np.ndarray | list[np.ndarray],
        scene: PlanningScene | None = None,
        gripper_closed: bool = False,
        _t0: float | None = None,
        _checker=None,
    ) -> PlanResult:
        """A collision-free trajectory from `start` to the joint goal (or the nearest reachable
        one of several goals)."""
        from .rrt import rrt_connect, shortcut

        t0 = time.perf_counter() if _t0 is None else _t0
        c = self.config
        q0 = self._start(start)
        if isinstance(q0, str):
            return PlanResult.fail(PlanFailure.INVALID_INPUT, q0, time.perf_counter() - t0)
        checker = _checker if _checker is not None else self.checker(scene)
        hits = self._start_contacts(checker, q0) if _checker is None else []
        if hits:
            return PlanResult.fail(
                PlanFailure.START_IN_COLLISION, f"start collides: {hits[0]}", time.perf_counter() - t0
            )
        goals = [np.asarray(g, dtype=np.float64) for g in (goal if isinstance(goal, list) else [goal])]
        free_goals, first_hits = [], None
        for g in goals:
            if not self._kin().within_limits(g, LIMIT_SLACK):
                continue
            g = np.clip(g, self.kin.lower, self.kin.upper)
            # plan_to_pose has relaxed its goals on its own checker already
            hits = self._goal_contacts(checker, g) if _checker is None else []
            if hits:
                first_hits = first_hits or hits
            else:
                free_goals.append(g)
        if not free_goals:
            what = first_hits[0] if first_hits else "outside the joint limits"
            return PlanResult.fail(
                PlanFailure.GOAL_IN_COLLISION, f"goal configuration collides: {what}", time.perf_counter() - t0
            )
        kin = self.kin

        def edge_free(a, b):
            return checker.edge_free(a, b, c.collision_resolution)

        deadline = t0 + c.timeout_s
        attempts, last = 0, None
        # A path checked at `collision_resolution` can still graze an obstacle between its
        # samples; the retimed trajectory is re-checked on other samples, and on a hit the
        # search runs again (new random samples) while time is left.
        while time.perf_counter() < deadline:
            attempts += 1
            outcome = rrt_connect(
                q0,
                free_goals,
                lambda: self.rng.uniform(kin.lower, kin.upper),
                edge_free,
                c.step_size,
                c.max_iterations,
                deadline,
                try_direct=attempts == 1,
            )
            self.last_stats = {"rrt_iterations": outcome.iterations, "rrt_nodes": outcome.nodes, "attempts": attempts}
            if outcome.path is None:
                if not outcome.timed_out:
                    return PlanResult.fail(
                        PlanFailure.TIMEOUT,
                        f"RRT-Connect found no path in {outcome.iterations} iterations",
                        time.perf_counter() - t0,
                    )
                break
            path = shortcut(outcome.path, edge_free, c.shortcut_iterations, self.rng)
            last = self._finish(path, checker, gripper_closed, t0)
            self.last_stats["checks"] = checker.checks
            if last.success:
                return last
        if last is not None:
            last.message += f" ({attempts} searches)"
            return last
        return PlanResult.fail(
            PlanFailure.TIMEOUT, f"RRT-Connect found no path in {c.timeout_s} s", time.perf_counter() - t0
        )

    @typed_outcome
    def plan_to_pose(
        self, start: np.ndarray, goal: Pose, scene: PlanningScene | None = None, gripper_closed: bool = False
    ) -> PlanResult:
        t0 = time.perf_counter()
        c = self.config
        q0 = self._start(start)
        if isinstance(q0, str):
            return PlanResult.fail(PlanFailure.INVALID_INPUT, q0, time.perf_counter() - t0)
        checker = self.checker(scene)
        hits = self._start_contacts(checker, q0)
        if hits:
            return PlanResult.fail(
                PlanFailure.START_IN_COLLISION, f"start collides: {hits[0]}", time.perf_counter() - t0
            )

        def free_solutions(count: int) -> list[np.ndarray]:
            return self._kin().ik_solutions(
                goal,
                q0,
                count=count,
                restarts=c.ik_restarts,
                accept=lambda q: not checker.contacts(q, first_only=True, exact=True),
                pos_tol=c.ik_position_tolerance,
                rot_tol=c.ik_rotation_tolerance,
                rng=self.rng,
            )

        # The nearest free solution first; more goal candidates only when the direct line fails.
        padded_hits: list[tuple[str, str]] = []

        def usable(candidates: list[np.ndarray]) -> list[np.ndarray]:
            """Those that pass the padded check near the goal (and register its relaxation)."""
            out = []
            for q in candidates:
                hits = self._goal_contacts(checker, q)
                padded_hits.extend(hits)
                if not hits:
                    out.append(q)
            return out

        solutions = usable(free_solutions(1))
        if solutions and c.goal_candidates > 1 and not checker.edge_free(q0, solutions[0], c.collision_resolution):
            more = [q for q in free_solutions(c.goal_candidates) if np.max(np.abs(q - solutions[0])) > 1e-2]
            solutions += usable(more[: c.goal_candidates - 1])
        if not solutions and padded_hits:
            return PlanResult.fail(
                PlanFailure.GOAL_IN_COLLISION,
                f"the goal is within the padding ({c.padding} m) of an obstacle: {padded_hits[0]}",
                time.perf_counter() - t0,
            )
        if not solutions:
            any_ik = self.kin.ik(
                goal,
                q0,
                restarts=c.ik_restarts,
                rng=self.rng,
                pos_tol=c.ik_position_tolerance,
                rot_tol=c.ik_rotation_tolerance,
            )
            if any_ik is None:
                return PlanResult.fail(
                    PlanFailure.NO_IK, f"no IK solution for the goal {goal}", time.perf_counter() - t0
                )
            hits = checker.contacts(any_ik, first_only=True, exact=True)
            return PlanResult.fail(
                PlanFailure.GOAL_IN_COLLISION,
                f"every IK solution of the goal collides, e.g. {hits[0]}",
                time.perf_counter() - t0,
            )
        return self.plan_to_joints(q0, solutions, scene, gripper_closed, _t0=t0, _checker=checker)

    @typed_outcome
    def track(
        self, start: np.ndarray, waypoints: Pose, scene: PlanningScene | None = None, gripper_closed: bool = False
    ) -> PlanResult:
        t0 = time.perf_counter()
        q0 = self._start(start)
        if isinstance(q0, str):
            return PlanResult.fail(PlanFailure.INVALID_INPUT, q0, time.perf_counter() - t0)
        # tracking samples are dense (a few mm of TCP travel), so the exact hulls are used
        checker = self.checker(scene, padded=False)
        hits = self._start_contacts(checker, q0)
        if hits:
            return PlanResult.fail(
                PlanFailure.START_IN_COLLISION, f"start collides: {hits[0]}", time.perf_counter() - t0
            )
        qs, failure, ends = self._track_joints(q0, waypoints)
        if failure is not None:
            failure.planning_time = time.perf_counter() - t0
            return failure
        hit = checker.first_collision(qs, self.config.collision_resolution)
        if hit is not None:
            return PlanResult.fail(
                PlanFailure.PATH_IN_COLLISION,
                f"tracking sample {hit[0] + 1}/{len(qs) - 1} collides: {hit[1][0]}",
                time.perf_counter() - t0,
                followed=_followed(ends, hit[0] + 1),
            )
        return self._finish(qs, checker, gripper_closed, t0, tracking=True)
