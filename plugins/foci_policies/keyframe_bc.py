"""Action-centric baseline: the scene's point cloud in, world-frame TCP keyposes out.

This is the paradigm of RVT-2 and 3D Diffuser Actor (observations mapped to gripper actions),
not either system: the recipe's point-cloud encoder on the merged task-object cloud, pooled,
then an MLP regressing two keyposes per subtask (segment start and end, found by the recipe's
segmenter) as xyz + 6D rotation, trained with L1 on the demo(s). Augmentation moves scene and
keyposes together by a random planar offset.
"""

from __future__ import annotations

import json
import time
from pathlib import Path
from typing import Callable

import numpy as np

from foci_core.errors import DataFileError, FociError
from foci_core.interfaces import Policy, Simulator
from foci_core.se3 import Pose
from foci_core.types import Demo, EpisodeFailure, EpisodeResult, TaskSpec

from .config import KeyframeBCConfig
from .execution import Executor, allowed_contacts, executor_for, held_object

WEIGHTS = "keyframe_bc.pt"


def scene_cloud(clouds: dict[str, np.ndarray], objects: tuple[str, ...], count: int,
                rng: np.random.Generator) -> np.ndarray:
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
            self.head = nn.Sequential(nn.Linear(2 * width + 3, 256), nn.GELU(), nn.Linear(256, 256), nn.GELU(),
                                      nn.Linear(256, outputs * 9))

        def forward(self, points):
            centre = points.mean(1, keepdim=True)
            tokens, _ = self.encoder(points - centre)
            pooled = torch.cat([tokens.mean(1), tokens.max(1).values, centre[:, 0]], -1)
            out = self.head(pooled).view(points.shape[0], outputs, 9)
            # positions relative to the scene centre, so a shifted scene shifts the keyposes
            return torch.cat([out[..., :3] + centre, out[..., 3:]], -1)

    return KeyposeRegressor()


class KeyframeBCPolicy(Policy):
    """Action-centric keyframe regression from the scene cloud."""

    config_class = KeyframeBCConfig

    def __init__(self, config: KeyframeBCConfig | None = None):
        super().__init__(config)
        self.net = None
        self.objects: tuple[str, ...] = ()
        self._executor: Executor | None = None

    def _build(self, outputs: int):
        choice = self.parts.recipe.parts["pointcloud_encoder"]
        encoder = self.parts.registry.build("pointcloud_encoder", choice.canonical, choice.config)
        return _network(encoder.build(self.config.width), self.config.width, outputs)

    def train(self, demos: list[Demo], task: TaskSpec, out_dir: Path,
              progress: Callable[[dict[str, float]], None] | None = None) -> Path:
        import torch

        c = self.config
        rng = np.random.default_rng(c.seed)
        scenes, targets = [], []
        for demo in demos:
            segments = self.parts.segmenter.segment(demo, task)
            keys = np.concatenate([demo.tcp_poses[[s.t_start, s.t_goal]].vector9() for s in segments])
            first = demo.observations[min(demo.observations)]
            scenes.append(first.clouds)
            targets.append(keys)
        outputs = len(targets[0])
        with torch.random.fork_rng(devices=[]):
            torch.manual_seed(c.seed)
            net = self._build(outputs)
            optimiser = torch.optim.AdamW(net.parameters(), lr=c.lr, weight_decay=c.weight_decay)
            for step in range(c.steps):
                batch_p, batch_t = [], []
                for _ in range(c.batch_size):
                    i = rng.integers(len(scenes))
                    shift = np.zeros(3)
                    shift[:2] = rng.uniform(-c.augment_translation, c.augment_translation, 2)
                    batch_p.append(scene_cloud(scenes[i], task.objects, c.num_points, rng) + shift)
                    t = targets[i].copy()
                    t[:, :3] += shift
                    batch_t.append(t)
                p = torch.tensor(np.stack(batch_p), dtype=torch.float32)
                t = torch.tensor(np.stack(batch_t), dtype=torch.float32)
                pred = net(p)
                loss = (pred[..., :3] - t[..., :3]).abs().mean() + 0.1 * (pred[..., 3:] - t[..., 3:]).abs().mean()
                optimiser.zero_grad()
                loss.backward()
                torch.nn.utils.clip_grad_norm_(net.parameters(), 1.0)
                optimiser.step()
                if progress is not None:
                    progress({"step": step + 1, "total_steps": c.steps, "loss": loss.item()})
        torch.save({"state_dict": net.state_dict(), "outputs": outputs, "objects": list(task.objects)},
                   out_dir / WEIGHTS)
        (out_dir / "policy.json").write_text(json.dumps({"task": task.name, "policy": "keyframe-bc",
                                                         "final_loss": loss.item()}, indent=2) + "\n")
        return out_dir

    def load(self, checkpoint: Path) -> None:
        import torch

        path = Path(checkpoint) / WEIGHTS
        if not path.is_file():
            raise DataFileError(f"{checkpoint}: not a keyframe-bc checkpoint (no {WEIGHTS})")
        data = torch.load(path, weights_only=False)
        torch.set_num_threads(1)  # the same sums in every process that runs episodes (see FociPolicy.load)
        self.net = self._build(data["outputs"])
        self.net.load_state_dict(data["state_dict"])
        self.net.eval()
        self.objects = tuple(data["objects"])

    def run_episode(self, simulator: Simulator, task: TaskSpec, seed: int) -> EpisodeResult:
        import torch

        started = time.perf_counter()
        if self.net is None:
            raise FociError("the keyframe-bc policy has no weights: train it or load a checkpoint first")
        observation = simulator.reset(task, seed)
        executor = self._executor = executor_for(self._executor, simulator, self.parts, self.config.execution)
        rng = np.random.default_rng(seed)
        with torch.no_grad():
            p = torch.tensor(scene_cloud(observation.clouds, self.objects, self.config.num_points, rng)[None],
                             dtype=torch.float32)
            keys = Pose.from_vector9(self.net(p)[0].double().numpy())

        def result(success: bool, failure: EpisodeFailure | None = None, reason: str = "") -> EpisodeResult:
            return EpisodeResult(task.name, seed, success, failure, reason, time.perf_counter() - started, {})

        meshes = {n: simulator.object_mesh(n) for n in task.objects}
        for index, subtask in enumerate(task.subtasks):
            held = held_object(task, index)
            scene = executor.scene(simulator.object_poses(), meshes, held, allowed_contacts(subtask))
            outcome = executor.move(keys[2 * index: 2 * index + 2], scene, closed=simulator.gripper_closed())
            if not outcome.ok:
                return result(False, outcome.failure, f"subtask {index}: {outcome.reason}")
            executor.gripper_event(subtask)
            if subtask.gripper_event == "close" and not simulator.is_grasping(subtask.target):
                return result(False, EpisodeFailure.GRASP, f"subtask {index}: '{subtask.target}' not in hand")
            if subtask.gripper_event == "open":
                executor.retreat(executor.scene(simulator.object_poses(), meshes, None, allowed_contacts(subtask)))
        executor.settle()
        success = simulator.success()
        return result(success, None if success else EpisodeFailure.EXECUTION,
                      "" if success else "keyposes executed, success check failed")
