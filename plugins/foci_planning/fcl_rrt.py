"""The `fcl-rrt` motion planner: python-fcl collision checking and RRT-Connect on top of the
shared kinematics (`kinematic.KinematicPlanner`); `set_embodiment` makes it check a mounted
gripper's geometry."""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np

from foci_core.geometry.se3 import Pose
from foci_core.parts.interfaces import Embodiment
from foci_core.robot.kinematics import RobotKinematics
from foci_core.types import PlanFailure, PlanningScene, PlanResult, RobotDescription

from .config import FclRrtConfig
from .kinematic import LIMIT_SLACK, KinematicPlanner, Refusal, typed_outcome, waypoints_reached


class FclRrtPlanner(KinematicPlanner):
    """RRT-Connect in joint space with python-fcl collision checks, shortcuts and TOPP-RA."""

    config_class = FclRrtConfig

    def __init__(self, config: FclRrtConfig | None = None):
        super().__init__(config)
        if self.config.embodiment != "panda":  # the robot's own hand needs no part; another, said now if missing
            from foci_core.plugins.registry import get_registry

            get_registry().resolve("embodiment", self.config.embodiment)
        self.collision_model = None
        self._embodiment: Embodiment | None = None
        self._by_opening: dict[float, object] = {}  # collision models with the fingers set apart
        self._gripper_shapes: list = []  # the embodiment's own geometry, where it has one
        self.last_stats: dict[str, float] = {}

    def setup(
        self, robot: RobotDescription | dict[str, Path] | None = None, dt: float = 0.05, base_pose: Pose | None = None
    ) -> None:
        from .collision import RobotCollisionModel

        super().setup(robot, dt, base_pose)
        self.collision_model = RobotCollisionModel(self.kin, self.robot.srdf, padding=self.config.padding)
        self._by_opening = {}
        if self._embodiment is None and self.config.embodiment != "panda":
            from foci_core.plugins.registry import get_registry

            self._embodiment = get_registry().build("embodiment", self.config.embodiment, {})
        if self._embodiment is not None:
            self.set_embodiment(self._embodiment)

    def set_embodiment(self, embodiment: Embodiment | None) -> None:
        """Collision-check this gripper's geometry instead of the robot's own hand (None, or an
        embodiment without finger geometry: the robot's own)."""
        self._embodiment = embodiment
        self._gripper_shapes = embodiment.finger_geometry() if embodiment is not None else []
        self._by_opening = {}
        if self.collision_model is not None:
            self._mount(self.collision_model)

    def _mount(self, model) -> None:
        """Put the embodiment's gripper on `model` (none with finger geometry: the robot's own)."""
        if self._gripper_shapes:
            model.set_gripper_geometry(self._gripper_shapes, self._embodiment.tcp_offset)
        else:
            model.set_gripper_geometry(None)

    def _model_for(self, opening: float | None):
        """The collision model with the robot's fingers `opening` apart (m; None, or a robot
        without finger joints: the description's own). Another gripper's geometry stays as it is
        given. One model per millimetre of opening, made once: the fingers' links are fixed joints
        of the kinematic model, so they move apart only in a model of their own."""
        from .collision import RobotCollisionModel

        fingers = self.robot.finger_joints if self.robot is not None else ()
        if opening is None or not fingers or self._gripper_shapes:
            return self.collision_model
        key = round(max(float(opening), 0.0), 3)
        model = self._by_opening.get(key)
        if model is None:
            held = self.robot.with_joint_positions({j: key / len(fingers) for j in fingers})
            kin = RobotKinematics(held, base_pose=self.kin.base_pose)
            model = RobotCollisionModel(kin, self.robot.srdf, padding=self.config.padding)
            self._mount(model)
            self._by_opening[key] = model
        return model

    def checker(self, scene: PlanningScene | None, padded: bool = True):
        """A collision checker for `scene` (the fingers at its `finger_opening`); `padded` grows
        the robot by `config.padding`."""
        from .collision import CollisionChecker

        self._kin()
        if self.collision_model is None:
            self.setup()
        scene = scene or PlanningScene()
        return CollisionChecker(
            self._model_for(scene.finger_opening), scene, mesh_mode=self.config.mesh_mode, padded=padded
        )

    def _start_contacts(self, checker, q0: np.ndarray) -> list[tuple[str, str]]:
        """Contacts at the start that make planning impossible (see `contact_escape`)."""
        return checker.relax_endpoint(q0, self.config.contact_escape, leave_contacts=True)

    def _free_start(self, checker, q0: np.ndarray) -> None:
        """A `Refusal` (START_IN_COLLISION) where the start collides (`_start_contacts`)."""
        hits = self._start_contacts(checker, q0)
        if hits:
            raise Refusal(PlanFailure.START_IN_COLLISION, f"start collides: {hits[0]}")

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
        checker = _checker if _checker is not None else self.checker(scene)
        if _checker is None:  # a checker given: the caller has checked the start with it
            self._free_start(checker, q0)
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
        checker = self.checker(scene)
        self._free_start(checker, q0)

        def free_solutions(count: int) -> list[np.ndarray]:
            return self._kin().ik_solutions(
                goal,
                q0,
                count=count,
                restarts=c.ik_restarts,
                accept=lambda q: not checker.contacts(q, first_only=True, exact=True),
                settings=self.ik_settings,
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
        if not solutions and not padded_hits:
            any_ik = self._ik(goal, q0)
            if any_ik is None:
                return PlanResult.fail(
                    PlanFailure.NO_IK, f"no IK solution for the goal {goal}", time.perf_counter() - t0
                )
            hits = checker.contacts(any_ik, first_only=True, exact=True)
            if hits:
                return PlanResult.fail(
                    PlanFailure.GOAL_IN_COLLISION,
                    f"every IK solution of the goal collides, e.g. {hits[0]}",
                    time.perf_counter() - t0,
                )
            # the seeded solve found a free solution that the restarts missed: it is the goal
            solutions = usable([any_ik])
        if not solutions:
            return PlanResult.fail(
                PlanFailure.GOAL_IN_COLLISION,
                f"the goal is within the padding ({c.padding} m) of an obstacle: {padded_hits[0]}",
                time.perf_counter() - t0,
            )
        return self.plan_to_joints(q0, solutions, scene, gripper_closed, _t0=t0, _checker=checker)

    @typed_outcome
    def track(
        self, start: np.ndarray, waypoints: Pose, scene: PlanningScene | None = None, gripper_closed: bool = False
    ) -> PlanResult:
        t0 = time.perf_counter()
        q0 = self._start(start)
        # tracking samples are dense (a few mm of TCP travel), so the exact hulls are used
        checker = self.checker(scene, padded=False)
        self._free_start(checker, q0)
        qs, ends = self._track_joints(q0, waypoints)
        hit = checker.first_collision(qs, self.config.collision_resolution)
        if hit is not None:
            return PlanResult.fail(
                PlanFailure.PATH_IN_COLLISION,
                f"tracking sample {hit[0] + 1}/{len(qs) - 1} collides: {hit[1][0]}",
                time.perf_counter() - t0,
                followed=waypoints_reached(ends, hit[0] + 1),
            )
        return self._finish(qs, checker, gripper_closed, t0, tracking=True)
