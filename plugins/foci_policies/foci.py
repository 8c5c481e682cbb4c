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
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from foci_core.errors import FociError
from foci_core.geometry.se3 import Pose
from foci_core.parts.interfaces import (
    Embodiment,
    GoalHead,
    MotionPlanner,
    PointCloudEncoder,
    PoseEstimator,
    Segmenter,
    Simulator,
    TextEncoder,
)
from foci_core.types import (
    GRIPPER,
    Demo,
    EpisodeFailure,
    EpisodeResult,
    InteractionKind,
    Mesh,
    TaskSpec,
)

from .base import PlanningPolicy, Segments
from .config import FociPolicyConfig
from .episode import RETRY, EpisodeState, standoff_waypoints
from .execution import move_first_that_plans
from .grasp_order import reachable_first
from .manifest import MANIFEST, check_kind, read_manifest, write_manifest
from .outcomes import Correction
from .pushing import PushGoal, carry_push, cut_at_contact, goal_frame, push_direction
from .regrounding import reground
from .samples import SampleBuilder, relation_axes
from .subtask_rules import carried, ends_compliant, held_object

MODEL_PARTS = ("pointcloud_encoder", "text_encoder", "goal_head")  # what the interaction models are made of
# horizon auto: poses per segment the samples carry, which each model resamples to its own horizon
AUTO_SEGMENT_POSES = 64


class FociPolicy(PlanningPolicy):
    """Foci Policy: object-centric interaction segments, then collision-free planning."""

    config_class = FociPolicyConfig
    checkpoint_file, checkpoint_kind = MANIFEST, "Foci policy"
    uses = PlanningPolicy.uses + ("simulator", "choices") + MODEL_PARTS

    def __init__(self, config: FociPolicyConfig | None = None):
        super().__init__(config)
        self.predictors: dict[str, Any] = {}
        self.push_goals: dict[str, dict[int, PushGoal]] = {}  # task -> subtask index -> push
        self.seen: dict[str, dict[str, list]] = {}  # task -> object -> the demos' start rotations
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
            seen=self.seen.get(task.name, {}),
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
            task_samples, task_pushes = self.training_samples(demos.get(task.name, []), task, given)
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
            **({"push_goals": pushes} if pushes else {}),
            "seen_rotations": {t.name: self.seen.get(t.name, {}) for t in tasks},
        }
        write_manifest(out_dir, manifest, paths)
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

    def training_samples(
        self, demos: list[Demo], task: TaskSpec, segments: Segments | None = None
    ) -> tuple[list, dict[int, PushGoal]]:
        """The task's training samples, and each pushing subtask's demonstrated push."""
        if not demos:
            raise FociError(f"no demos to train task '{task.name}' on")
        simulator = self.simulator
        if not all(d.meshes for d in demos):  # the simulator's meshes stand in for missing ones
            simulator.reset(task, demos[0].seed)
        view, pushes = self._cut(demos, task)
        self.seen[task.name] = self.seen_rotations(view, task)
        builder = self._builder(simulator, task, demos[0].seed)
        return builder.for_demos(view, task, self.segments_of(view, task, segments)), pushes

    def load(self, checkpoint: Path) -> None:
        from foci_policies.model.inference import load

        checkpoint = Path(checkpoint)
        manifest, models = read_manifest(checkpoint)
        import torch

        # A fixed thread count, whatever process runs the episodes (a Ray worker starts with one,
        # this process with one per core): sums split over other thread counts round apart.
        # One by default: OpenMP spinning costs more than it gives on models this small.
        torch.set_num_threads(self.config.training.threads or 1)
        given = self._given_parts()
        self.predictors = {kind: load(path, given=given) for kind, path in models.items()}
        for kind, predictor in self.predictors.items():
            check_kind(checkpoint / MANIFEST, kind, models[kind], predictor.kind.value)
        self.push_goals = {
            task: {int(i): PushGoal.from_dict(g) for i, g in goals.items()}
            for task, goals in manifest.get("push_goals", {}).items()
        }
        self.seen = manifest.get("seen_rotations", {})  # none in checkpoints written before they were kept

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
        for name in episode.keep_models_apart(observation):
            clouds[name] = builder.cloud_in(observation, name, episode.estimates[name])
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
                    reground(episode, builder, observation, clouds, index, force=index in retried)
                if self.config.execution.feedback.every_steps > 0:

                    def monitor(index=index) -> Correction | None:
                        return reground(episode, builder, simulator.observe(), clouds, index, carry=True)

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
                    ordered = reachable_first(
                        episode,
                        index,
                        ways,
                        set(clouds),
                        lambda i, source, o=observation: self._predict(episode, builder, o, clouds, i, source),
                        lambda i, path, offset: self._waypoints(episode, i, path, offset),
                        self._push_goal(task, index + 1),
                        self.config.execution.partial_push,
                    )
                    candidates = ordered or candidates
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

                def see_moved(name=subtask.moves) -> Pose | None:
                    """The pushed object as the camera sees it now, at rest after a stroke."""
                    seen = builder.object_cloud(simulator.observe(), name, episode.mesh(name))
                    return None if seen is None else seen[1]

                outcome = carry_push(
                    episode,
                    index,
                    subtask,
                    scene,
                    self._push_goal(task, index),
                    self.config.execution.partial_push,
                    see_moved if self.config.execution.push_again > 0 else None,
                )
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
                tcp[len(tcp) - 1],
                self.config.approach_standoff,
                push_direction(episode, subtask, self._push_goal(episode.task, index)),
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
            frame = goal_frame(episode, subtask)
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

    def _push_goal(self, task: TaskSpec, index: int) -> PushGoal | None:
        """Subtask `index`'s demonstrated push, as the checkpoint holds it (None: it pushes nothing)."""
        return self.push_goals.get(task.name, {}).get(index)
