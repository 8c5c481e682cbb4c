"""Action-centric baseline: the scene's point cloud in, world-frame TCP keyposes out.

This is the paradigm of RVT-2 and 3D Diffuser Actor (observations mapped to gripper actions),
not either system: the recipe's point-cloud encoder on the merged task-object cloud, pooled,
then an MLP regressing two keyposes per subtask (segment start and end, found by the recipe's
segmenter) as xyz + 6D rotation, trained with L1 on the demo(s). Augmentation moves scene and
keyposes together by a random planar offset.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import numpy as np

from foci_core.errors import FociError
from foci_core.files import atomic_output, write_json_atomic
from foci_core.geometry.se3 import Pose
from foci_core.parts.interfaces import Embodiment, MotionPlanner, PointCloudEncoder, PoseEstimator, Segmenter, Simulator
from foci_core.types import Demo, EpisodeResult, TaskSpec

from .base import PlanningPolicy, Segments
from .config import KeyframeBCConfig
from .episode import EpisodeState

WEIGHTS = "keyframe_bc.pt"


def scene_cloud(
    clouds: dict[str, np.ndarray], objects: tuple[str, ...], count: int, rng: np.random.Generator
) -> np.ndarray:
    points = np.concatenate([clouds[n] for n in objects if n in clouds and len(clouds[n])])
    index = rng.choice(len(points), size=count, replace=len(points) < count)
    return points[index]


def _network(encoder_module, width: int, outputs: int):
    import torch
    from torch import nn

    class KeyposeRegressor(nn.Module):
        def __init__(self):
            super().__init__()
            self.encoder = encoder_module
            self.head = nn.Sequential(
                nn.Linear(2 * width + 3, 256), nn.GELU(), nn.Linear(256, 256), nn.GELU(), nn.Linear(256, outputs * 9)
            )

        def forward(self, points):
            centre = points.mean(1, keepdim=True)
            tokens, _ = self.encoder(points - centre)
            pooled = torch.cat([tokens.mean(1), tokens.max(1).values, centre[:, 0]], -1)
            out = self.head(pooled).view(points.shape[0], outputs, 9)
            # positions relative to the scene centre, so a shifted scene shifts the keyposes
            return torch.cat([out[..., :3] + centre, out[..., 3:]], -1)

    return KeyposeRegressor()


class KeyframeBCPolicy(PlanningPolicy):
    """Action-centric keyframe regression from the scene cloud."""

    config_class = KeyframeBCConfig
    checkpoint_file, checkpoint_kind = WEIGHTS, "keyframe-bc"
    uses = PlanningPolicy.uses + ("pointcloud_encoder",)

    def __init__(self, config: KeyframeBCConfig | None = None):
        super().__init__(config)
        self.net = None
        self.objects: tuple[str, ...] = ()
        self.encoder: PointCloudEncoder | None = None

    def connect(
        self,
        *,
        segmenter: Segmenter,
        pose_estimator: PoseEstimator,
        planner: MotionPlanner,
        embodiment: Embodiment,
        pointcloud_encoder: PointCloudEncoder,
    ) -> None:
        super().connect(segmenter=segmenter, pose_estimator=pose_estimator, planner=planner, embodiment=embodiment)
        self.encoder = pointcloud_encoder

    def _build(self, outputs: int):
        """A fresh network on a fresh module of the recipe's encoder."""
        return _network(self.encoder.build(self.config.width), self.config.width, outputs)

    def train(
        self,
        demos: list[Demo],
        task: TaskSpec,
        out_dir: Path,
        progress: Callable[[dict[str, float]], None] | None = None,
        segments: Segments | None = None,
    ) -> Path:
        import torch

        c = self.config
        scenes, targets = [], []
        view = self.learning_view(demos, task)
        for demo, cuts in zip(view, self.segments_of(view, task, segments)):
            keys = np.concatenate([demo.tcp_poses[[s.t_start, s.t_goal]].vector9() for s in cuts])
            first = demo.observations[min(demo.observations)]
            scenes.append({n: first.clouds[n] for n in task.objects if len(first.clouds.get(n, ()))})
            targets.append(keys)
        outputs = len(targets[0])
        rng = np.random.default_rng(c.seed)

        def batch(count: int, draw: np.random.Generator):
            items = [self._augmented(scenes[i], targets[i], draw) for i in draw.integers(len(scenes), size=count)]
            return (
                torch.tensor(np.stack([p for p, _ in items]), dtype=torch.float32),
                torch.tensor(np.stack([t for _, t in items]), dtype=torch.float32),
            )

        def loss_of(net, p, t):
            pred = net(p)
            return (pred[..., :3] - t[..., :3]).abs().mean() + 0.1 * (pred[..., 3:] - t[..., 3:]).abs().mean()

        # The training length is chosen on the demos: held-out scenes are the demos moved by
        # augmentations drawn from a stream of their own; the weights with the lowest held-out
        # loss are kept, and training stops when it has not improved for `patience` checks.
        held_out = batch(c.validation_scenes, np.random.default_rng([c.seed, 1]))
        best = (float("inf"), 0, None)
        with torch.random.fork_rng(devices=[]):
            torch.manual_seed(c.seed)
            net = self._build(outputs)
            optimiser = torch.optim.AdamW(net.parameters(), lr=c.lr, weight_decay=c.weight_decay)
            for step in range(1, c.steps + 1):
                net.train()
                loss = loss_of(net, *batch(c.batch_size, rng))
                optimiser.zero_grad()
                loss.backward()
                torch.nn.utils.clip_grad_norm_(net.parameters(), 1.0)
                optimiser.step()
                if step % c.validate_every == 0 or step == c.steps:
                    net.eval()
                    with torch.no_grad():
                        held = float(loss_of(net, *held_out))
                    if held < best[0]:
                        best = (held, step, {k: v.clone() for k, v in net.state_dict().items()})
                    if progress is not None:
                        progress({"step": step, "total_steps": c.steps, "loss": loss.item(), "held_out": held})
                    if step - best[1] >= c.patience * c.validate_every:
                        break
        with atomic_output(out_dir / WEIGHTS) as tmp:
            torch.save({"state_dict": best[2], "outputs": outputs, "objects": list(task.objects)}, tmp)
        write_json_atomic(
            out_dir / "policy.json",
            {
                "task": task.name,
                "policy": "keyframe-bc",
                "chosen_step": best[1],
                "steps_run": step,
                "held_out_loss": round(best[0], 5),
            },
        )
        return out_dir

    def _augmented(
        self, clouds: dict[str, np.ndarray], keys: np.ndarray, rng: np.random.Generator
    ) -> tuple[np.ndarray, np.ndarray]:
        """One training scene: each object's cloud with Foci's per-cloud augmentation (rigid
        jitter, point dropout, noise), then scene and keyposes moved together by a planar rigid
        motion (yaw about the scene's centre, a shift on the table)."""
        from foci_policies.model.dataset import augment_cloud

        c = self.config
        per_object = max(1, c.num_points // max(1, len(clouds)))
        points = np.concatenate([augment_cloud(cloud, per_object, c.augmentation, rng) for cloud in clouds.values()])
        points = points[rng.choice(len(points), size=c.num_points, replace=len(points) < c.num_points)]
        centre = np.array([*points[:, :2].mean(axis=0), 0.0])
        yaw = np.radians(rng.uniform(-c.augment_yaw_deg, c.augment_yaw_deg))
        shift = np.array([*rng.uniform(-c.augment_translation, c.augment_translation, 2), 0.0])
        motion = (
            Pose.from_rt(None, centre + shift)
            @ Pose.from_axis_angle(np.array([0.0, 0.0, yaw]))
            @ Pose.from_rt(None, -centre)
        )
        moved_keys = (motion @ Pose.from_vector9(keys)).vector9()
        return points @ motion.rotation.T + motion.translation, moved_keys

    def load(self, checkpoint: Path) -> None:
        import torch

        data = torch.load(self._checkpoint_path(checkpoint), weights_only=False)
        torch.set_num_threads(1)  # the same sums in every process that runs episodes (see FociPolicy.load)
        self.net = self._build(data["outputs"])
        self.net.load_state_dict(data["state_dict"])
        self.net.eval()
        self.objects = tuple(data["objects"])

    def run_episode(self, simulator: Simulator, task: TaskSpec, seed: int) -> EpisodeResult:
        import torch

        if self.net is None:
            raise FociError("the keyframe-bc policy has no weights: train it or load a checkpoint first")
        observation = simulator.reset(task, seed)
        executor = self.executor(simulator)
        episode = EpisodeState(simulator, task, seed, executor, self.config.execution)
        episode.begin(observation)
        rng = np.random.default_rng(seed)
        with torch.no_grad():
            p = torch.tensor(
                scene_cloud(observation.clouds, self.objects, self.config.num_points, rng)[None], dtype=torch.float32
            )
            keys = Pose.from_vector9(self.net(p)[0].double().numpy())
        # obstacles: the task objects as the recipe's pose estimator sees them, like every policy
        episode.estimate_all(observation, self.pose_estimator)
        for index, subtask in enumerate(task.subtasks):
            pair = keys[2 * index : 2 * index + 2]
            failed = episode.act(index, subtask, pair)
            if failed is not None:
                return failed
        return episode.finish("keyposes executed")
