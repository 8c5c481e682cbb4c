"""The Foci Policy (and, with horizon 1, the goal-only baseline).

Train: samples from the demos (segments, estimated poses, canonical clouds) -> one interaction
model for the GOIs and one for the OOIs. Act, per subtask: estimate the target's (and the held
source's) pose, canonicalise the clouds, predict tau_rel, map it into the world
(GOI: T_tcp = T_tgt T_rel; OOI: T_tcp = T_tgt T_rel T_ofs with the grasp offset
T_ofs = T_src^-1 T_tcp), through the gripper adapter, then plan to the first waypoint and track
the rest. Open loop by default: everything is observed once, at the start.
"""

from __future__ import annotations

import json
import time
from pathlib import Path
from typing import Any, Callable

import numpy as np

from foci_core.errors import DataFileError, FociError
from foci_core.interfaces import Policy, Simulator
from foci_core.se3 import Pose
from foci_core.types import (GRIPPER, Demo, EpisodeFailure, EpisodeResult, InteractionKind, Mesh,
                             TaskSpec)

from .config import FociPolicyConfig
from .execution import Executor, PoseCheck, allowed_contacts, executor_for, held_object
from .samples import SampleBuilder

MANIFEST = "policy.json"


class FociPolicy(Policy):
    """Foci Policy: object-centric interaction segments, then collision-free planning."""

    config_class = FociPolicyConfig

    def __init__(self, config: FociPolicyConfig | None = None):
        super().__init__(config)
        self.predictors: dict[str, Any] = {}
        self._executor: Executor | None = None
        self._meshes: dict[tuple[str, int, str], Mesh] = {}

    # ------------------------------------------------------------------ configs
    def model_config(self) -> dict[str, Any]:
        c = self.config
        recipe_parts = self.parts.recipe.parts
        choice = {k: {"name": recipe_parts[k].canonical, "params": recipe_parts[k].config.model_dump(mode="json")}
                  for k in ("pointcloud_encoder", "text_encoder", "goal_head")}
        return {**choice, "width": c.width, "heads": c.heads, "fusion_layers": c.fusion_layers,
                "horizon": c.horizon, "num_points": c.num_points, "pose_features": c.pose_features}

    def _builder(self, simulator: Simulator, task: TaskSpec, demo_seed: int) -> SampleBuilder:
        c = self.config

        def mesh(name: str) -> Mesh | None:
            return self._mesh(simulator, task, demo_seed, name)

        return SampleBuilder(self.parts.segmenter, self.parts.pose_estimator, mesh, c.horizon, c.num_points,
                             c.voxel_size, c.sampling, c.gripper_points, seed=c.training.seed,
                             symmetries=task.symmetries,
                             gripper=self.parts.embodiment.gripper_cloud(c.gripper_points))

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
    def train(self, demos: list[Demo], task: TaskSpec, out_dir: Path,
              progress: Callable[[dict[str, float]], None] | None = None) -> Path:
        from foci_model.training import train_interactions

        if not demos:
            raise FociError(f"no demos to train task '{task.name}' on")
        simulator = self.parts.simulator
        if not all(d.meshes for d in demos):  # the simulator's meshes stand in for missing ones
            simulator.reset(task, demos[0].seed)
        samples = self._builder(simulator, task, demos[0].seed).for_demos(demos, task)
        paths = train_interactions(samples, self.model_config(), self.config.training, out_dir / "models",
                                   progress=progress)
        manifest = {"task": task.name, "policy": "foci", "horizon": self.config.horizon,
                    "samples": len(samples), "models": {k: str(Path(p).relative_to(out_dir)) for k, p in paths.items()}}
        (out_dir / MANIFEST).write_text(json.dumps(manifest, indent=2) + "\n")
        return out_dir

    def load(self, checkpoint: Path) -> None:
        from foci_model.inference import load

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
        self.predictors = {kind: load(checkpoint / rel) for kind, rel in manifest["models"].items()}

    # ------------------------------------------------------------------ acting
    def executor(self, simulator: Simulator) -> Executor:
        self._executor = executor_for(self._executor, simulator, self.parts, self.config.execution)
        return self._executor

    def run_episode(self, simulator: Simulator, task: TaskSpec, seed: int) -> EpisodeResult:
        started = time.perf_counter()
        if not self.predictors:
            raise FociError("the foci policy has no model: train it or load a checkpoint first")
        observation = simulator.reset(task, seed)
        self._meshes = {k: m for k, m in self._meshes.items() if k[1] != int(seed)}  # this scene's, fresh
        executor = self.executor(simulator)
        builder = self._builder(simulator, task, seed)
        check = PoseCheck()
        info: dict[str, Any] = {"predicted_tcp": [], "plan_seconds": 0.0}

        def result(success: bool, failure: EpisodeFailure | None = None, reason: str = "") -> EpisodeResult:
            off = check.worst_offender(self.config.execution)
            if not success and off is not None:
                failure, reason = EpisodeFailure.POSE_ESTIMATE, f"{off}; then {reason}"
            info["pose_errors"] = {k: [round(t, 4), round(r, 2)] for k, (t, r) in check.errors.items()}
            return EpisodeResult(task.name, seed, success, failure, reason, time.perf_counter() - started, info)

        estimates: dict[str, Pose] = {}
        clouds: dict[str, np.ndarray] = {}
        for name in task.objects:  # open loop: every object is seen once, before the robot moves
            seen = builder.object_cloud(observation, name)
            if seen is not None:
                clouds[name], estimates[name] = seen
                check.add(name, estimates[name], observation.object_poses[name], task.symmetries.get(name))
        grasp_offset: Pose | None = None
        for index, subtask in enumerate(task.subtasks):
            if index > 0 and self.config.reobserve:
                # Re-estimate what the robot has moved (the held object); untouched objects keep
                # their first estimate: from one fixed camera the arm now hides them in part.
                observation = simulator.observe()
                held_now = held_object(task, index)
                if held_now is not None:
                    estimates.pop(held_now, None)
                    clouds.pop(held_now, None)
            for name in (subtask.target, subtask.source):
                if name == GRIPPER or name in estimates:
                    continue
                seen = builder.object_cloud(observation, name)
                if seen is None:
                    return result(False, EpisodeFailure.POSE_ESTIMATE, f"'{name}' not visible to the camera")
                clouds[name], estimates[name] = seen
                check.add(name, estimates[name], observation.object_poses[name], task.symmetries.get(name))
            predictor = self.predictors.get(subtask.kind.value)
            if predictor is None:
                raise FociError(f"the checkpoint has no {subtask.kind.value} model for task '{task.name}'")
            target_pose = estimates[subtask.target]
            if subtask.kind == InteractionKind.GOI:
                source_cloud, source_pose = builder.gripper, executor.canonical_tcp()
            else:
                source_cloud, source_pose = clouds[subtask.source], estimates[subtask.source]
                if grasp_offset is None or (index > 0 and self.config.reobserve):
                    # closed loop: the offset as the held object is seen now (catches slip in hand)
                    grasp_offset = source_pose.inv() @ executor.canonical_tcp()
            trajectories = predictor.predict(source_cloud, clouds[subtask.target], subtask.instruction,
                                             samples=self.config.samples,
                                             source_in_target=target_pose.inv() @ source_pose, seed=seed)
            held = held_object(task, index)
            poses = dict(estimates)
            if held is not None and held in poses:
                poses[held] = executor.canonical_tcp() @ grasp_offset.inv()  # carried with the hand
            meshes = {n: self._mesh(simulator, task, seed, n) for n in poses}
            scene = executor.scene(poses, meshes, held, allowed_contacts(subtask))
            outcome = None
            for k in range(len(trajectories)):  # best mode first; the next if it cannot be reached
                rel = trajectories[k]
                tcp = target_pose @ rel if subtask.kind == InteractionKind.GOI else target_pose @ rel @ grasp_offset
                outcome = executor.move(tcp, scene, closed=simulator.gripper_closed())
                info["plan_seconds"] += outcome.plan_seconds
                if outcome.ok or outcome.moved or k == len(trajectories) - 1:
                    info["predicted_tcp"].append(tcp.translation.tolist())
                    break
            if not outcome.ok:
                return result(False, outcome.failure, f"subtask {index} ({subtask.instruction}): {outcome.reason}")
            executor.gripper_event(subtask)
            if subtask.gripper_event == "close":
                if not simulator.is_grasping(subtask.target):
                    return result(False, EpisodeFailure.GRASP, f"subtask {index}: '{subtask.target}' not in hand")
                # T_ofs = T_src^-1 T_tcp, with the source pose the policy believes (open loop)
                grasp_offset = estimates[subtask.target].inv() @ executor.canonical_tcp()
            elif subtask.gripper_event == "open":
                executor.retreat(executor.scene(poses, meshes, None, allowed_contacts(subtask)))
                grasp_offset = None
        executor.settle()
        success = simulator.success()
        return result(success, None if success else EpisodeFailure.EXECUTION,
                      "" if success else "every step ran, but the task's success check failed")
