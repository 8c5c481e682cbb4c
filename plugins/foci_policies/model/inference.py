"""Inference: canonical clouds and an instruction give the relative trajectory.

    predictor = load("runs/x/models/ooi/model.pt")
    traj = predictor.predict(source_cloud, target_cloud, "insert the peg", samples=5)  # Pose (5, n)

The first of the K trajectories is the most likely mode; the others are samples of the goal
distribution (identical copies for a one-stage head). Poses are the source in the target frame.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import torch

from foci_core.errors import FociError
from foci_core.geometry.se3 import Pose
from foci_core.plugins.registry import Registry
from foci_core.running import stopwatch
from foci_core.types import InteractionKind

from . import checkpoint
from .config import ModelConfig, PartChoice
from .dataset import _check_cloud, sample_points
from .model import GivenParts, build_model


class Predictor:
    def __init__(self, data: dict[str, Any], registry: Registry | None = None, given: GivenParts | None = None):
        resolved = data["resolved"]
        cfg = ModelConfig(**data["model_config"])
        # Rebuild exactly the parts that were trained: canonical names, full parameters.
        for kind in ("pointcloud_encoder", "text_encoder", "goal_head"):
            setattr(cfg, kind, PartChoice(name=resolved[kind]["name"], params=resolved[kind]["params"]))
        self.config = cfg
        self._registry = registry
        self._text_encoder = None
        self.model = self._build_model(cfg, resolved["text_dim"], given)
        self.model.load_state_dict(data["state_dict"])
        self.model.eval()
        self.kind = InteractionKind(data["kind"])
        self.metrics = data.get("metrics", {})
        self.path = data.get("path")
        self.tasks = data.get("tasks", [])
        self.versions = data.get("versions", {})
        self._text_cache = {k: v.numpy() for k, v in data["text_cache"].items()}

    def _build_model(self, cfg: ModelConfig, text_dim: int, given: GivenParts | None):
        built = build_model(cfg, self._registry, given)
        if built.resolved["text_dim"] != text_dim:
            raise FociError(
                f"checkpoint {cfg.text_encoder.name} text width {text_dim} differs from the "
                f"installed encoder's {built.resolved['text_dim']}"
            )
        self._text_encoder = built.text_encoder
        return built.model

    @property
    def horizon(self) -> int:
        return self.config.horizon

    def embed(self, instruction: str) -> np.ndarray:
        """The instruction's embedding; instructions seen in training come from the checkpoint."""
        if instruction not in self._text_cache:
            self._text_cache[instruction] = self._text_encoder.encode([instruction])[0]
        return self._text_cache[instruction]

    @stopwatch.timed("inference")
    def predict(
        self,
        source_cloud: np.ndarray,
        target_cloud: np.ndarray,
        instruction: str,
        samples: int = 1,
        source_in_target: Pose | None = None,
        seed: int = 0,
    ) -> Pose:
        """Pose (samples, n): relative trajectories, most likely mode first."""
        if samples < 1:
            raise FociError(f"samples must be at least 1, got {samples}")
        rng = np.random.default_rng(seed)
        src = sample_points(_check_cloud(source_cloud, "source_cloud", 0), self.config.num_points, rng)
        tgt = sample_points(_check_cloud(target_cloud, "target_cloud", 0), self.config.num_points, rng)
        pose = None
        if self.config.pose_features:
            if source_in_target is None:
                raise FociError("this model was trained with pose_features: pass source_in_target")
            pose = torch.from_numpy(source_in_target.vector9().reshape(1, 9).astype(np.float32))
        generator = torch.Generator().manual_seed(seed)
        out = self.model.predict(
            torch.from_numpy(src[None].astype(np.float32)),
            torch.from_numpy(tgt[None].astype(np.float32)),
            torch.from_numpy(self.embed(instruction)[None].astype(np.float32)),
            pose,
            samples=samples,
            generator=generator,
        )
        return Pose.from_vector9(out[0].double().numpy())


def load(path: str | Path, registry: Registry | None = None, given: GivenParts | None = None) -> Predictor:
    """A predictor from `model.pt` (or from the folder holding it); `given`: see `build_model`."""
    return Predictor(checkpoint.read(Path(path)), registry, given)
