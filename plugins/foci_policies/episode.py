"""What every policy does around its own predictions in one episode, done one way for all.

`EpisodeState` keeps what the robot believes about the scene: each task object's estimated pose
(from the recipe's pose estimator, once, before the robot moves), the held object carried with
the hand at the grasp offset measured when it closed, and the episode's obstacles from the first
observation. It builds each subtask's planning scene from those beliefs, fires the gripper events,
and scores the episode. True state is read only for scoring and failure labels.
"""

from __future__ import annotations

import time
from typing import Any

import numpy as np

from foci_core.geometry.se3 import Pose
from foci_core.geometry.symmetry import pose_error, upright_turns
from foci_core.parts.interfaces import PoseEstimator, Simulator
from foci_core.parts.privileged import FAILURE_LABEL, SCORING, privileged
from foci_core.running import stopwatch
from foci_core.types import (
    GRIPPER,
    EpisodeFailure,
    EpisodeResult,
    InteractionKind,
    Mesh,
    Observation,
    PlanningScene,
    SubtaskSpec,
    TaskSpec,
)

from .config import ExecutionSettings
from .execution import Executor, move_first_that_plans
from .models_apart import apart_by_their_models
from .outcomes import PoseCheck
from .subtask_rules import allowed_contacts, approach_contacts, carried, ends_compliant, held_object, passengers

# what `gripper_event` returns for a grasp that closed on nothing and is to be tried again
RETRY = "retry"


class EpisodeState:
    def __init__(
        self, simulator: Simulator, task: TaskSpec, seed: int, executor: Executor, settings: ExecutionSettings
    ):
        self.sim = simulator
        self.task = task
        self.seed = int(seed)
        self.executor = executor
        self.settings = settings
        self.started = time.perf_counter()
        self.check = PoseCheck()
        self.estimates: dict[str, Pose] = {}
        self.meshes: dict[str, Mesh] = {}
        self.grasp_offset: Pose | None = None  # T_obj^-1 T_tcp of the held object
        self.info: dict[str, Any] = {}

    # ------------------------------------------------------------------ beliefs
    def mesh(self, name: str) -> Mesh:
        if name not in self.meshes:
            self.meshes[name] = self.sim.object_mesh(name)
        return self.meshes[name]

    def begin(self, observation: Observation) -> None:
        """Fix the episode's obstacles from the first observation."""
        self.info["obstacles"] = self.executor.observe_scene(observation, self.task.objects)

    def believe(self, name: str, pose: Pose, observation: Observation) -> None:
        """Take `pose` as the estimate of `name` (graded against the truth, for the record;
        a marker's frame says only where it is, so only its position is graded)."""
        self.estimates[name] = pose
        symmetry = "sphere" if name in self.task.markers else self.task.symmetries.get(name)
        self.check.add(name, pose, observation, symmetry)

    @stopwatch.timed("perception")
    def estimate_markers(self, observation: Observation) -> None:
        """Place the task's markers (bodiless goal targets) at the centres of their points."""
        from foci_core.perception.markers import marker_estimate

        for name in self.task.markers:
            estimate = marker_estimate(observation, name)
            if estimate is not None:
                self.believe(name, estimate.pose, observation)

    @stopwatch.timed("perception")
    def keep_models_apart(self, observation: Observation) -> list[str]:
        """Turn the anchor of a jointed part that the estimates put off its joint, or whose models
        they overlap (a cabinet seen a half turn off, its back wall through its drawer's front:
        `models_apart`); returns the names turned. The turns are in the episode's info
        (`turned_apart`)."""
        turned = apart_by_their_models(self.task, self.estimates, self.mesh, seed=self.seed)
        for name, (pose, before, after, rule) in turned.items():
            self.believe(name, pose, observation)
            self.info.setdefault("turned_apart", []).append(
                {"object": name, "by": rule, "before": round(before, 3), "after": round(after, 3)}
            )
        return list(turned)

    @stopwatch.timed("perception")
    def estimate_all(self, observation: Observation, estimator: PoseEstimator, min_points: int = 10) -> None:
        """Estimate every task object the camera sees and has no estimate of yet."""
        self.estimate_markers(observation)
        for name in self.task.objects:
            if (
                name in self.estimates
                or name in self.task.markers
                or len(observation.clouds.get(name, ())) < min_points
            ):
                continue
            estimate = estimator.estimate(observation, name, self.mesh(name))
            if estimate.confidence > 0:
                self.believe(name, estimate.pose, observation)
                scale = estimate.info.get("scale")
                if scale is not None and scale != 1.0:  # the estimator fitted the model's size: plan with it
                    mesh = self.mesh(name)
                    self.meshes[name] = Mesh(
                        np.asarray(mesh.vertices, float) * float(scale), mesh.faces, vertex_colors=mesh.vertex_colors
                    )
        self.keep_models_apart(observation)

    def scene(
        self,
        index: int,
        subtask: SubtaskSpec,
        poses: dict[str, Pose] | None = None,
        allowed: set[tuple[str, str]] | None = None,
    ) -> PlanningScene:
        """Subtask `index`'s planning scene: every estimated object, the held one in the hand."""
        poses = dict(self.estimates if poses is None else poses)
        held = held_object(self.task, index)
        if held is not None and held in poses and self.grasp_offset is not None:
            poses[held] = self.executor.canonical_tcp() @ self.grasp_offset.inv()  # carried with the hand
        riding = passengers(self.task, index)  # they move with the held object, not in its way
        poses = {n: p for n, p in poses.items() if n not in self.task.markers and n not in riding}
        meshes = {n: self.mesh(n) for n in poses if n != GRIPPER}
        return self.executor.scene(
            poses,
            meshes,
            held if held in poses else None,
            allowed_contacts(subtask) if allowed is None else allowed,
            articulated=frozenset(n for pair in self.task.jointed_pairs() for n in pair),
        )

    def approach_scene(self, index: int, subtask: SubtaskSpec) -> PlanningScene:
        """The scene of the free move to a subtask's first waypoint: its target may not be touched."""
        return self.scene(index, subtask, allowed=approach_contacts(subtask))

    def turned(self, subtask: SubtaskSpec, tcp: Pose) -> list[Pose]:
        """`tcp` (a subtask's TCP waypoints) from the other sides of a symmetric object, the
        alternatives to try where `tcp` cannot be planned (nearest turns first; none when the
        settings turn them off):
        - a grasp: turned with the target by its symmetries about the vertical (a cube's quarter
          turns): the same object, held from another side;
        - a held object's place: each waypoint's object frame turned by the held object's
          symmetry (as about the vertical at the segment's end), the hand going round with it:
          the object takes the same room at every waypoint, the arm comes at it another way."""
        if not self.settings.symmetry_turns:
            return []
        if subtask.kind == InteractionKind.GOI:
            if subtask.target not in self.estimates:
                return []
            turns = upright_turns(self.estimates[subtask.target], self.task.symmetries.get(subtask.target))
            return [turn @ tcp for turn in turns[1:]]
        offset = self.grasp_offset
        if offset is None or subtask.source not in self.estimates:
            return []
        end = tcp[len(tcp) - 1] @ offset.inv()  # the held object at the segment's end
        out = []
        for turn in upright_turns(end, self.task.symmetries.get(subtask.source))[1:]:
            in_object = end.inv() @ turn @ end  # the symmetry, in the object's own frame
            out.append(tcp @ (offset.inv() @ in_object @ offset))
        return out

    def moved(self, name: str, believed: Pose, seen: Pose) -> tuple[float, float] | None:
        """How far (m, deg) `seen` is from `believed`, where it is more than the closed loop's
        tolerance (`feedback`), up to the object's symmetry; None where it stayed put."""
        symmetry = "sphere" if name in self.task.markers else self.task.symmetries.get(name)
        t, r = pose_error(seen, believed, symmetry)
        t, r = float(t), float(np.degrees(r))
        feedback = self.settings.feedback
        return (t, r) if t > feedback.moved_m or r > feedback.turned_deg else None

    def empty_grasp(self) -> bool:
        """Whether the fingers closed on nothing, as the gripper's own encoders read it."""
        width = self.sim.gripper_width()
        return width is not None and width < self.settings.feedback.empty_grasp_width

    # ------------------------------------------------------------------ acting
    def note(self, index: int, outcome) -> None:
        """Keep what the compliant tracker met in subtask `index` (forces, searches, a stop)."""
        if outcome.details:
            self.info.setdefault("compliance", {})[str(index)] = {**outcome.details, "reason": outcome.reason}

    def act(self, index: int, subtask: SubtaskSpec, tcp: Pose) -> EpisodeResult | None:
        """Move subtask `index`'s TCP waypoints `tcp` (or, where they cannot be planned, the same
        from the other sides of a symmetric object: `turned`) and fire its gripper event; the
        episode's result where either fails, else None. What a policy that predicts one set of
        waypoints per subtask does with them."""
        outcome, _ = move_first_that_plans(
            self.executor,
            [tcp, *self.turned(subtask, tcp)],
            scene=self.scene(index, subtask),
            closed=self.sim.gripper_closed(),
            approach_scene=self.approach_scene(index, subtask),
            compliant=ends_compliant(subtask),
            target=subtask.target,
            carried=carried(self.task, subtask),
        )
        self.note(index, outcome)
        if not outcome.ok:
            return self.result(False, outcome.failure, f"subtask {index}: {outcome.reason}")
        return self.gripper_event(index, subtask)

    def gripper_event(self, index: int, subtask: SubtaskSpec, retry_empty: bool = False) -> EpisodeResult | str | None:
        """Fire the subtask's gripper event; a failed grasp ends the episode (its result). With
        `retry_empty`, a grasp that closed on nothing (`empty_grasp`) is opened again and lifted
        clear instead, and `RETRY` returned: the policy tries it once more."""
        self.executor.gripper_event(subtask)
        if subtask.gripper_event == "close" and retry_empty and self.empty_grasp():
            self.info.setdefault("empty_grasps", []).append(index)
            self.sim.set_gripper(False)
            self.executor.retreat(self.scene(index, subtask))
            return RETRY
        if subtask.gripper_event == "close":
            with privileged(FAILURE_LABEL):
                in_hand = self.sim.is_grasping(subtask.target)
            if not in_hand:
                return self.result(False, EpisodeFailure.GRASP, f"subtask {index}: '{subtask.target}' not in hand")
            if subtask.target in self.estimates:
                # T_ofs = T_obj^-1 T_tcp, with the object pose the policy believes (open loop)
                self.grasp_offset = self.estimates[subtask.target].inv() @ self.executor.canonical_tcp()
        elif subtask.gripper_event == "open":
            released = held_object(self.task, index)
            if released is not None and released in self.estimates and self.grasp_offset is not None:
                self.estimates[released] = (
                    self.executor.canonical_tcp() @ self.grasp_offset.inv()
                )  # where it was let go
            self.grasp_offset = None
            self.executor.retreat(self.scene(index + 1, subtask))
        return None

    def result(self, success: bool, failure: EpisodeFailure | None = None, reason: str = "") -> EpisodeResult:
        off = self.check.worst_offender(self.settings)
        if not success and off is not None:
            failure, reason = EpisodeFailure.POSE_ESTIMATE, f"{off}; then {reason}"
        self.info["pose_errors"] = {k: [round(t, 4), round(r, 2)] for k, (t, r) in self.check.errors.items()}
        return EpisodeResult(
            self.task.name, self.seed, success, failure, reason, time.perf_counter() - self.started, self.info
        )

    def finish(self, what: str = "every step ran") -> EpisodeResult:
        """Hold still, then score."""
        self.executor.settle()
        with privileged(SCORING):
            success = self.sim.success()
        return self.result(
            success,
            None if success else EpisodeFailure.EXECUTION,
            "" if success else f"{what}, but the task's success check failed",
        )


def standoff_waypoints(goal: Pose, distance: float, along: np.ndarray | None = None) -> Pose:
    """[stand-off, goal]: the goal TCP pose backed off `distance` along its approach axis (TCP
    z), or against the world direction `along` (a push's), keeping its orientation."""
    if along is None:
        back = goal @ Pose.from_rt(None, np.array([0.0, 0.0, -distance]))
    else:
        back = Pose.from_rt(None, -distance * np.asarray(along, float)) @ goal
    return Pose(np.stack([back.matrix, goal.matrix]))
