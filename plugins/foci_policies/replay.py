"""Replay Policy (the paper's baseline): the demo's TCP keyframes carried to the new scene.

Keyframes per subtask are the TCP poses at the segment's start and end (pre-pick / pick,
pre-place / place), found by the recipe's segmenter. At test time each subtask's keyframes move
with the rigid transform that Generalized ICP finds between the demo's and the test scene's
clouds of the subtask's target object.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import numpy as np

from foci_core.errors import FociError
from foci_core.files import atomic_output, write_json_atomic
from foci_core.geometry.se3 import Pose
from foci_core.parts.interfaces import Simulator
from foci_core.types import Demo, EpisodeFailure, EpisodeResult, TaskSpec

from .base import PlanningPolicy, Segments
from .config import ReplayConfig
from .episode import EpisodeState

KEYFRAMES = "replay.npz"


def gicp(
    source: np.ndarray, target: np.ndarray, voxel: float, max_distance: float, iterations: int
) -> tuple[Pose, float]:
    """Rigid transform taking `source` points onto `target` (Generalized ICP, open3d).

    Started from the centroid offset at four yaw angles (objects rest on a table, so yaw is the
    large unknown); the fit with the best fitness, then lowest RMSE, wins. Returns (pose, fitness).
    """
    import open3d as o3d

    def cloud(points: np.ndarray):
        pc = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(np.asarray(points, float)))
        pc = pc.voxel_down_sample(voxel)
        pc.estimate_covariances(o3d.geometry.KDTreeSearchParamKNN(20))
        return pc

    src, dst = cloud(source), cloud(target)
    c_src, c_dst = np.asarray(source).mean(0), np.asarray(target).mean(0)
    criteria = o3d.pipelines.registration.ICPConvergenceCriteria(max_iteration=iterations)
    best = None
    for yaw in (0.0, np.pi / 2, np.pi, 3 * np.pi / 2):
        rot = Pose.from_axis_angle(np.array([0.0, 0.0, yaw]))
        init = Pose.from_rt(None, c_dst) @ rot @ Pose.from_rt(None, -c_src)
        fit = o3d.pipelines.registration.registration_generalized_icp(
            src,
            dst,
            max_distance,
            init.matrix,
            o3d.pipelines.registration.TransformationEstimationForGeneralizedICP(),
            criteria,
        )
        key = (fit.fitness, -fit.inlier_rmse)
        if best is None or key > best[0]:
            best = (key, np.asarray(fit.transformation).copy())
    return Pose(best[1]), float(best[0][0])


class ReplayPolicy(PlanningPolicy):
    """Replay: demo TCP keyframes carried to the new scene by Generalized ICP."""

    config_class = ReplayConfig
    checkpoint_file, checkpoint_kind = KEYFRAMES, "replay"

    def __init__(self, config: ReplayConfig | None = None):
        super().__init__(config)
        self.keyframes: Pose | None = None  # (subtasks, 2)
        self.clouds: list[np.ndarray] = []

    def learning_view(self, demos: list[Demo], task: TaskSpec) -> list[Demo]:
        """The first demo, as perceived: the method replays one."""
        return super().learning_view(demos[:1], task)

    def train(
        self,
        demos: list[Demo],
        task: TaskSpec,
        out_dir: Path,
        progress: Callable[[dict[str, float]], None] | None = None,
        segments: Segments | None = None,
    ) -> Path:
        if not demos:
            raise FociError(f"no demos to replay for task '{task.name}'")
        demo = self.learning_view(demos, task)[0]
        keyframes, clouds = [], {}
        for seg in self.segments_of([demo], task, segments)[0]:
            keyframes.append(np.stack([demo.tcp_poses.matrix[seg.t_start], demo.tcp_poses.matrix[seg.t_goal]]))
            seen = [
                s
                for s in sorted(demo.observations)
                if s <= seg.t_start and len(demo.observations[s].clouds.get(seg.target, ())) >= 10
            ]
            if not seen:
                raise FociError(
                    f"demo {demo.task} seed {demo.seed}: '{seg.target}' is never seen before "
                    f"subtask {seg.subtask_index}"
                )
            clouds[f"cloud{seg.subtask_index}"] = demo.observations[seen[-1]].clouds[seg.target]
        with atomic_output(out_dir / KEYFRAMES) as tmp:
            np.savez(tmp, keyframes=np.stack(keyframes), **clouds)
        write_json_atomic(out_dir / "policy.json", {"task": task.name, "policy": "replay", "demo_seed": demo.seed})
        return out_dir

    def load(self, checkpoint: Path) -> None:
        data = np.load(self._checkpoint_path(checkpoint))
        self.keyframes = Pose(data["keyframes"])
        self.clouds = [data[f"cloud{i}"] for i in range(len(data["keyframes"]))]

    def run_episode(self, simulator: Simulator, task: TaskSpec, seed: int) -> EpisodeResult:
        if self.keyframes is None:
            raise FociError("the replay policy has no keyframes: train it or load a checkpoint first")
        observation = simulator.reset(task, seed)
        executor = self.executor(simulator)
        c = self.config
        episode = EpisodeState(simulator, task, seed, executor, c.execution)
        episode.begin(observation)
        episode.info["fitness"] = []
        # the planning scene from the policy's own estimates, like every other policy's
        episode.estimate_all(observation, self.pose_estimator)
        for index, subtask in enumerate(task.subtasks):
            test_cloud = observation.clouds.get(subtask.target)
            if test_cloud is None or len(test_cloud) < 10:
                return episode.result(False, EpisodeFailure.POSE_ESTIMATE, f"'{subtask.target}' not visible")
            transfer, fitness = gicp(self.clouds[index], test_cloud, c.voxel_size, c.max_correspondence, c.iterations)
            episode.info["fitness"].append(round(fitness, 3))
            keys = transfer @ self.keyframes[index]
            failed = episode.act(index, subtask, keys)
            if failed is not None:
                return failed
        return episode.finish("keyframes executed")
