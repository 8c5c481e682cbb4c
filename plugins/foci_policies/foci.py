"""The Foci Policy (and, with horizon 1, the goal-only baseline).

Train: samples from the demos (segments, estimated poses, canonical clouds) -> one interaction
model for the GOIs and one for the OOIs. Act, per subtask: estimate the target's (and the held
source's) pose, canonicalise the clouds, predict tau_rel, map it into the world
(GOI: T_tcp = T_tgt T_rel; OOI: T_tcp = T_tgt T_rel T_ofs with the grasp offset
T_ofs = T_src^-1 T_tcp), through the gripper adapter, then plan to the first waypoint and track
the rest. Open loop by default: everything is observed once, at the start. Closed loop
(`execution.closed_loop`): the target and the held object are seen again at each segment's start
(and every `feedback.every_steps` while tracking); where one moved, the waypoints still to come
are carried into its new frame and re-planned from where the arm is, and an empty grasp is tried
once more.
"""

from __future__ import annotations

import dataclasses
import json
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from foci_core.errors import DataFileError, FociError
from foci_core.files import write_json_atomic
from foci_core.interfaces import (
    Embodiment,
    GoalHead,
    MotionPlanner,
    PointCloudEncoder,
    PoseEstimator,
    Segmenter,
    Simulator,
    TextEncoder,
)
from foci_core.se3 import Pose
from foci_core.symmetry import equivalent_nearest
from foci_core.types import (
    GRIPPER,
    ROBOT_BASE,
    Demo,
    EpisodeFailure,
    EpisodeResult,
    InteractionKind,
    Mesh,
    SubtaskSpec,
    TaskSpec,
)

from .base import PlanningPolicy, Segments
from .config import FociPolicyConfig
from .episode import RETRY, EpisodeState, standoff_waypoints
from .execution import Correction, StepOutcome, carried, ends_compliant, held_object, move_first_that_plans
from .pushing import PushGoal, cut_at_contact, push_path
from .samples import SampleBuilder, relation_axes

MANIFEST = "policy.json"
MODEL_PARTS = ("pointcloud_encoder", "text_encoder", "goal_head")  # what the interaction models are made of
# horizon auto: poses per segment the samples carry, which each model resamples to its own horizon
AUTO_SEGMENT_POSES = 64


class FociPolicy(PlanningPolicy):
    """Foci Policy: object-centric interaction segments, then collision-free planning."""

    config_class = FociPolicyConfig
    uses = PlanningPolicy.uses + ("simulator", "choices") + MODEL_PARTS

    def __init__(self, config: FociPolicyConfig | None = None):
        super().__init__(config)
        self.predictors: dict[str, Any] = {}
        self.push_goals: dict[str, dict[int, PushGoal]] = {}  # task -> subtask index -> push
        self.simulator: Simulator | None = None  # for the demos' meshes where a demo file has none
        self.choices: dict[str, Any] = {}
        self.model_parts: dict[str, Any] = {}  # kind -> the recipe's encoder or head, built once
        self._meshes: dict[tuple[str, int, str], Mesh] = {}

    def connect(
        self,
        *,
        segmenter: Segmenter,
        pose_estimator: PoseEstimator,
        planner: MotionPlanner,
        embodiment: Embodiment,
        simulator: Simulator,
        choices: dict[str, Any],
        pointcloud_encoder: PointCloudEncoder,
        text_encoder: TextEncoder,
        goal_head: GoalHead,
    ) -> None:
        super().connect(segmenter=segmenter, pose_estimator=pose_estimator, planner=planner, embodiment=embodiment)
        self.simulator, self.choices = simulator, choices
        self.model_parts = {
            "pointcloud_encoder": pointcloud_encoder,
            "text_encoder": text_encoder,
            "goal_head": goal_head,
        }

    def _given_parts(self) -> dict[str, tuple[str, Any]]:
        """The recipe's encoders and head, by their names: the model is made of them
        (`foci_policies.model.model.build_model`), not of others built again."""
        return {kind: (self.choices[kind].canonical, part) for kind, part in self.model_parts.items()}

    # ------------------------------------------------------------------ configs
    def model_config(self) -> dict[str, Any]:
        c = self.config
        choice = {
            k: {"name": self.choices[k].canonical, "params": self.choices[k].config.model_dump(mode="json")}
            for k in MODEL_PARTS
        }
        return {
            **choice,
            "width": c.width,
            "heads": c.heads,
            "fusion_layers": c.fusion_layers,
            "horizon": c.horizon,
            "num_points": c.num_points,
            "pose_features": c.pose_features,
            **(
                {
                    "waypoint_spacing": c.waypoint_spacing,
                    "waypoint_turn_deg": c.waypoint_turn_deg,
                    "max_horizon": c.max_horizon,
                }
                if c.horizon == "auto"
                else {}
            ),
        }

    def _builder(self, simulator: Simulator, task: TaskSpec, demo_seed: int) -> SampleBuilder:
        c = self.config

        def mesh(name: str) -> Mesh | None:
            return self._mesh(simulator, task, demo_seed, name)

        poses = AUTO_SEGMENT_POSES if c.horizon == "auto" else c.horizon
        return SampleBuilder(
            self.segmenter,
            self.pose_estimator,
            mesh,
            poses,
            c.num_points,
            c.voxel_size,
            c.sampling,
            c.gripper_points,
            seed=c.training.seed,
            symmetries=task.symmetries,
            gripper=self.embodiment.gripper_cloud(c.gripper_points),
        )

    def _mesh(self, simulator: Simulator, task: TaskSpec, seed: int, name: str) -> Mesh | None:
        """The object's mesh in the scene of episode `seed` (known-model assumption, as with
        FoundationPose in the paper): objects can differ per seed (PegInsertionSide's sizes, the
        object-scale perturbation), so the cache is per seed."""
        if name == GRIPPER:
            return None
        key = (task.name, int(seed), name)
        if key not in self._meshes:
            try:
                self._meshes[key] = simulator.object_mesh(name)
            except Exception:  # the simulator was not reset to this task yet
                simulator.reset(task, seed)
                self._meshes[key] = simulator.object_mesh(name)
        return self._meshes[key]

    # ------------------------------------------------------------------ training
    def multitask(self) -> bool:
        return self.config.multitask

    def train(
        self,
        demos: list[Demo],
        task: TaskSpec,
        out_dir: Path,
        progress: Callable[[dict[str, float]], None] | None = None,
        segments: Segments | None = None,
    ) -> Path:
        return self.train_tasks(
            {task.name: demos}, [task], out_dir, progress, None if segments is None else {task.name: segments}
        )

    def train_tasks(
        self,
        demos: dict[str, list[Demo]],
        tasks: list[TaskSpec],
        out_dir: Path,
        progress: Callable[[dict[str, float]], None] | None = None,
        segments: dict[str, Segments] | None = None,
    ) -> Path:
        """One GOI and one OOI model over every task's samples: the instruction tells them apart.
        `segments` (task -> `segment`'s, as the segments stage recorded them) default to the
        segmenter's, found now."""
        from foci_policies.model.training import train_interactions

        samples, pushes = [], {}
        for task in tasks:
            given = None if segments is None else segments.get(task.name)
            task_samples, task_pushes = self._samples(demos.get(task.name, []), task, given)
            samples.extend(task_samples)
            if task_pushes:
                pushes[task.name] = {str(i): goal.to_dict() for i, goal in task_pushes.items()}
        paths = train_interactions(
            samples,
            self.model_config(),
            self.config.training,
            out_dir / "models",
            progress=progress,
            given=self._given_parts(),
        )
        manifest = {
            "tasks": [t.name for t in tasks],
            "policy": "foci",
            "horizon": self.config.horizon,
            "samples": len(samples),
            "models": {k: str(Path(p).relative_to(out_dir)) for k, p in paths.items()},
            **({"push_goals": pushes} if pushes else {}),
        }
        write_json_atomic(out_dir / MANIFEST, manifest)
        return out_dir

    def learning_view(self, demos: list[Demo], task: TaskSpec) -> list[Demo]:
        """The demos as perceived (`PlanningPolicy.learning_view`), each push cut at its
        contact: a push is learnt up to the contact and carried out from there."""
        return self._cut(demos, task)[0]

    def _cut(self, demos: list[Demo], task: TaskSpec) -> tuple[list[Demo], dict[int, PushGoal]]:
        # the paper's procedure: object poses along the demos as the estimator sees them at the
        # demos' observations, carried with the gripper through grasps (`labels: estimated`)
        cut = [cut_at_contact(d, task) for d in super().learning_view(demos, task)]
        if not cut:
            return [], {}
        return [d for d, _ in cut], {i: PushGoal.mean([goals[i] for _, goals in cut]) for i in cut[0][1]}

    def _samples(
        self, demos: list[Demo], task: TaskSpec, segments: Segments | None = None
    ) -> tuple[list, dict[int, PushGoal]]:
        """The task's training samples, and each pushing subtask's demonstrated push."""
        if not demos:
            raise FociError(f"no demos to train task '{task.name}' on")
        simulator = self.simulator
        if not all(d.meshes for d in demos):  # the simulator's meshes stand in for missing ones
            simulator.reset(task, demos[0].seed)
        view, pushes = self._cut(demos, task)
        builder = self._builder(simulator, task, demos[0].seed)
        return builder.for_demos(view, task, self.segments_of(view, task, segments)), pushes

    def is_checkpoint(self, folder: Path) -> bool:
        return (Path(folder) / MANIFEST).is_file()

    def load(self, checkpoint: Path) -> None:
        from foci_policies.model.inference import load

        checkpoint = Path(checkpoint)
        manifest_path = checkpoint / MANIFEST
        if not manifest_path.is_file():
            raise DataFileError(f"{checkpoint}: not a Foci policy checkpoint (no {MANIFEST})")
        manifest = json.loads(manifest_path.read_text())
        import torch

        # A fixed thread count, whatever process runs the episodes (a Ray worker starts with one,
        # this process with one per core): sums split over other thread counts round apart.
        # One by default: OpenMP spinning costs more than it gives on models this small.
        torch.set_num_threads(self.config.training.threads or 1)
        given = self._given_parts()
        self.predictors = {kind: load(checkpoint / rel, given=given) for kind, rel in manifest["models"].items()}
        self.push_goals = {
            task: {int(i): PushGoal.from_dict(g) for i, g in goals.items()}
            for task, goals in manifest.get("push_goals", {}).items()
        }

    # ------------------------------------------------------------------ acting
    def run_episode(self, simulator: Simulator, task: TaskSpec, seed: int) -> EpisodeResult:
        if not self.predictors:
            raise FociError("the foci policy has no model: train it or load a checkpoint first")
        observation = simulator.reset(task, seed)
        self._meshes = {k: m for k, m in self._meshes.items() if k[1] != int(seed)}  # this scene's, fresh
        executor = self.executor(simulator)
        executor.replanned = []
        builder = self._builder(simulator, task, seed)
        episode = EpisodeState(simulator, task, seed, executor, self.config.execution)
        episode.begin(observation)
        episode.info.update({"predicted_tcp": [], "plan_seconds": 0.0})
        clouds: dict[str, np.ndarray] = {}

        def see(name: str) -> bool:
            seen = builder.object_cloud(observation, name, episode.mesh(name))
            if seen is not None:
                clouds[name] = seen[0]
                episode.believe(name, seen[1], observation)
            return seen is not None

        episode.estimate_markers(observation)
        for name in task.objects:  # open loop: every object is seen once, before the robot moves
            if name not in task.markers:
                see(name)
        closed_loop = self.config.execution.closed_loop
        index, retried = 0, set()
        while index < len(task.subtasks):
            subtask = task.subtasks[index]
            executor.monitor = None
            if closed_loop:
                if index > 0 or index in retried:
                    # the target and the held object as they are now; where one moved, its new
                    # pose (and the held one's new grasp offset) before anything is predicted; a
                    # grasp tried again takes the target as seen now, moved or not
                    observation = simulator.observe()
                    self._reground(episode, builder, observation, clouds, index, force=index in retried)
                if self.config.execution.feedback.every_steps > 0:

                    def monitor(index=index) -> Correction | None:
                        return self._reground(episode, builder, simulator.observe(), clouds, index, carry=True)

                    executor.monitor = monitor
            elif index > 0 and self.config.reobserve:
                # Re-estimate what the robot has moved (the held object); untouched objects keep
                # their first estimate: from one fixed camera the arm now hides them in part.
                observation = simulator.observe()
                held_now = held_object(task, index)
                if held_now is not None and see(held_now):
                    # closed loop: the offset as the held object is seen now (catches slip in hand)
                    episode.grasp_offset = episode.estimates[held_now].inv() @ executor.canonical_tcp()
            for name in (subtask.target, subtask.source):
                if name != GRIPPER and name not in clouds and not see(name):
                    return episode.result(False, EpisodeFailure.POSE_ESTIMATE, f"'{name}' not visible to the camera")
            if subtask.kind == InteractionKind.GOI:
                source_pose = executor.canonical_tcp()
            else:
                if episode.grasp_offset is None:  # held without a grasp seen: as estimated now
                    episode.grasp_offset = episode.estimates[subtask.source].inv() @ executor.canonical_tcp()
                source_pose = executor.canonical_tcp() @ episode.grasp_offset.inv()
            predicted = self._predict(episode, builder, observation, clouds, index, source_pose)
            if isinstance(predicted, str):
                return episode.result(False, EpisodeFailure.POSE_ESTIMATE, predicted)
            trajectories, target_pose = predicted
            scene = episode.scene(index, subtask)
            if subtask.moves and executor.table is not None:  # a pushing tool runs just above the table
                scene = dataclasses.replace(
                    scene, allowed_contacts=scene.allowed_contacts | {(subtask.source, executor.table)}
                )
            approach = episode.approach_scene(index, subtask)  # the target is touched on the tracked part only
            correct = None
            if self.config.in_hand_correction and subtask.kind != InteractionKind.GOI:

                def correct(rest: Pose, index=index, subtask=subtask, target_pose=target_pose) -> Pose:
                    """At the first waypoint, near the interaction: the held object as seen now."""
                    offset = episode.grasp_offset
                    now = simulator.observe()
                    seen = builder.object_cloud(now, subtask.source, episode.mesh(subtask.source))
                    if seen is None:
                        return rest
                    episode.grasp_offset = seen[1].inv() @ executor.canonical_tcp()
                    episode.info["in_hand_correction_m"] = round(
                        float(np.linalg.norm((episode.grasp_offset.inv() @ offset).translation)), 4
                    )
                    return rest @ offset.inv() @ episode.grasp_offset

            candidates = []
            for rel in trajectories:  # best mode first; the next if it cannot be planned whole
                candidates.append(self._waypoints(episode, index, target_pose @ rel, episode.grasp_offset))
            # then the best mode from the other sides of a symmetric object
            candidates += episode.turned(subtask, candidates[0])
            if subtask.kind == InteractionKind.GOI and subtask.gripper_event == "close":
                # each as the gripper takes it (a Fetch hand may tip it to reach further), those
                # from which the held object's next moves can be followed first
                base = simulator.robot_base_pose()
                ways = [executor.embodiment.grasps(c, base) for c in candidates]
                candidates = [g for w in ways for g in w]
                if any(len(w) > 1 for w in ways):
                    candidates = self._reachable_first(episode, builder, observation, clouds, index, ways) or candidates
            outcome, chosen = move_first_that_plans(
                executor,
                candidates,
                scene=scene,
                closed=simulator.gripper_closed(),
                approach_scene=approach,
                correct=correct,
                compliant=ends_compliant(subtask),
                target=subtask.target,
                carried=carried(task, subtask),
            )
            episode.note(index, outcome)
            episode.info["plan_seconds"] += outcome.plan_seconds
            episode.info["predicted_tcp"].append(candidates[chosen].translation.tolist())
            episode.info.setdefault("candidate", []).append(chosen)
            if outcome.ok and subtask.moves:
                outcome = self._push(episode, index, subtask, scene)
            if not outcome.ok:
                return episode.result(
                    False, outcome.failure, f"subtask {index} ({subtask.instruction}): {outcome.reason}"
                )
            failed = episode.gripper_event(index, subtask, retry_empty=closed_loop and index not in retried)
            executor.monitor = None
            if failed is RETRY:  # closed on nothing: once more, from the target as seen again
                retried.add(index)
                continue
            if failed is not None:
                return failed
            index += 1
        return episode.finish()

    def _reground(
        self,
        episode: EpisodeState,
        builder: SampleBuilder,
        observation,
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

    def _push(self, episode: EpisodeState, index: int, subtask: SubtaskSpec, scene) -> StepOutcome:
        """From the contact the approach ended in, carry `subtask.moves` to its goal: the source
        keeps its offset to the object, which moves along the demonstrated direction in the goal
        frame to the demonstrated place."""
        sim, task = episode.sim, episode.task
        goal = self.push_goals.get(task.name, {}).get(index)
        if goal is None:
            raise FociError(f"the checkpoint has no push for subtask {index} of task '{task.name}': train it again")
        frame = self._goal_frame(episode, subtask)
        if frame is None:
            return StepOutcome(False, EpisodeFailure.POSE_ESTIMATE, f"the goal '{subtask.goal}' is not visible")
        moved = episode.estimates[subtask.moves]
        path = push_path(moved, frame, goal)
        if len(path) == 0:
            return StepOutcome(True)
        hand = episode.executor.canonical_tcp()
        source = hand if subtask.kind == InteractionKind.GOI else hand @ episode.grasp_offset.inv()
        contact = moved.inv() @ source  # the source in the moved object's frame, held from here
        tcp = path @ contact
        if subtask.kind != InteractionKind.GOI:
            tcp = tcp @ episode.grasp_offset
        outcome = episode.executor.track(
            tcp, scene, closed=sim.gripper_closed(), partial=self.config.execution.partial_push
        )
        reached = len(path) if outcome.followed is None else outcome.followed
        if outcome.ok:
            episode.estimates[subtask.moves] = path[reached - 1]
        episode.info["pushed_m"] = round(float(np.linalg.norm(path.translation[-1] - moved.translation)), 4)
        if outcome.followed is not None:  # cut short where the arm's reach ends
            episode.info["push_followed_m"] = round(
                float(np.linalg.norm(path.translation[reached - 1] - moved.translation)), 4
            )
        return outcome

    def _push_direction(self, episode: EpisodeState, index: int, subtask: SubtaskSpec) -> np.ndarray | None:
        """Where a pushing subtask will move its object (world, across the table), or None.
        A static goal for a push is its contact; it is approached along the push, from behind
        the contact, as a push starts: from above, a hook or peg would land on the object."""
        goal = self.push_goals.get(episode.task.name, {}).get(index) if subtask.moves else None
        frame = None if goal is None else self._goal_frame(episode, subtask)
        if frame is None:
            return None
        direction = frame.rotation @ goal.direction
        direction[2] = 0.0
        norm = float(np.linalg.norm(direction))
        return direction / norm if norm > 1e-9 else None

    def _waypoints(self, episode: EpisodeState, index: int, source_path: Pose, offset: Pose | None) -> Pose:
        """Subtask `index`'s TCP waypoints for the source's predicted world poses: the hand
        itself (a GOI) or the held object at `offset` (T_obj^-1 T_tcp)."""
        subtask = episode.task.subtasks[index]
        tcp = source_path if subtask.kind == InteractionKind.GOI else source_path @ offset
        if self.config.approach_standoff > 0 and not carried(episode.task, subtask):
            # a held drawer or lever cannot be backed off from its goal: it moves along its
            # joint only, so the static goal is gone to in a straight line
            return Pose(tcp.matrix[-1:])
        if self.config.approach_standoff > 0:
            return standoff_waypoints(
                tcp[len(tcp) - 1], self.config.approach_standoff, self._push_direction(episode, index, subtask)
            )
        return tcp

    def _predict(
        self, episode: EpisodeState, builder: SampleBuilder, observation, clouds: dict, index: int, source_pose: Pose
    ) -> tuple[list[Pose], Pose] | str:
        """Subtask `index`'s predicted relative trajectories (best mode first) and the target
        pose they are relative to, for the source at `source_pose`; or why the target is not
        seen."""
        task = episode.task
        subtask = task.subtasks[index]
        predictor = self.predictors.get(subtask.kind.value)
        if predictor is None:
            raise FociError(f"the checkpoint has no {subtask.kind.value} model for task '{task.name}'")
        target_pose, target_cloud = episode.estimates[subtask.target], clouds[subtask.target]
        if subtask.moves and subtask.contact_frame == "goal":  # learned in the goal frame's axes
            frame = self._goal_frame(episode, subtask)
            seen = (
                None
                if frame is None
                else builder.object_cloud(
                    observation, subtask.target, episode.mesh(subtask.target), relation_axes(task, index, frame=frame)
                )
            )
            if seen is None:
                return f"subtask {index}: the goal '{subtask.goal}' or '{subtask.target}' not seen"
            target_cloud, target_pose = seen
        source_cloud = builder.gripper if subtask.kind == InteractionKind.GOI else clouds[subtask.source]
        trajectories = predictor.predict(
            source_cloud,
            target_cloud,
            subtask.instruction,
            samples=self.config.samples,
            source_in_target=target_pose.inv() @ source_pose,
            seed=episode.seed,
        )
        return trajectories, target_pose

    def _reachable_first(
        self,
        episode: EpisodeState,
        builder: SampleBuilder,
        observation,
        clouds: dict,
        index: int,
        ways: list[list[Pose]],
    ) -> list[Pose] | None:
        """The grasp candidates of subtask `index` (each candidate's ways to take it, in turn),
        ordered by how much of the held object's next segment (and its push) the arm can follow
        from each, ties in their order. The next segment is predicted now, from where the object lies:
        open loop, the hand holds it there once grasped. None where it cannot be predicted, or
        the next segment is not the held object's: the order stands."""
        task, executor = episode.task, episode.executor
        name = task.subtasks[index].target
        following = task.subtasks[index + 1] if index + 1 < len(task.subtasks) else None
        if (
            following is None
            or following.kind == InteractionKind.GOI
            or following.source != name
            or name not in episode.estimates
            or following.target not in clouds
        ):
            return None
        obj = episode.estimates[name]
        predicted = self._predict(episode, builder, observation, clouds, index + 1, obj)
        if isinstance(predicted, str):
            return None
        trajectories, target_pose = predicted
        path = target_pose @ trajectories[0]  # the held object's poses, best mode
        path = Pose(path.matrix.reshape(-1, 4, 4))
        pushed = Pose.identity((0,))
        goal = self.push_goals.get(task.name, {}).get(index + 1) if following.moves else None
        frame = self._goal_frame(episode, following) if goal is not None else None
        if frame is not None and following.moves in episode.estimates:
            moved = episode.estimates[following.moves]
            # the held object keeps its offset to the pushed one
            pushed = push_path(moved, frame, goal) @ (moved.inv() @ path[len(path) - 1])

        partial = self.config.execution.partial_push and len(pushed) > 0

        def followed(grasp: Pose) -> float:
            """How much of the next moves the arm can follow from this grasp: 1 for all of
            them; the share of the push followed where a push may stop short; else 0."""
            offset = obj.inv() @ Pose(grasp.matrix.reshape(-1, 4, 4)[-1])
            tcp = self._waypoints(episode, index + 1, path, offset).matrix.reshape(-1, 4, 4)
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

    @staticmethod
    def _goal_frame(episode: EpisodeState, subtask: SubtaskSpec) -> Pose | None:
        """A pushing subtask's goal frame as the robot knows it now: its base, or a marker seen."""
        if subtask.goal == ROBOT_BASE:
            return episode.sim.robot_base_pose()
        return episode.estimates.get(subtask.goal)
