"""The interaction model: encoders + cross-attention fusion + a goal head, built from a ModelConfig.

Inputs are canonical clouds in metres; the model divides them by `cloud_scale` and normalises
translations of poses by `pos_mean` / `pos_scale` (buffers measured on the training set and
saved with the weights), so the same widths and learning rates suit small and large objects.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import torch
from torch import nn

from foci_core.plugins.registry import Registry, get_registry

from .config import ModelConfig
from .heads import POSE_DIM


class Fusion(nn.Module):
    """Cross-attention source<->target, then a Transformer encoder over all tokens; the readout
    token's output plus a max-pool over the tokens is the context H given to the head."""

    def __init__(self, width: int, heads: int, text_dim: int, layers: int, dropout: float, pose_token: bool):
        super().__init__()
        self.src_from_tgt = nn.MultiheadAttention(width, heads, dropout=dropout, batch_first=True)
        self.tgt_from_src = nn.MultiheadAttention(width, heads, dropout=dropout, batch_first=True)
        self.norm_src = nn.LayerNorm(width)
        self.norm_tgt = nn.LayerNorm(width)
        self.text_proj = nn.Linear(text_dim, width)
        self.pose_proj = (
            nn.Sequential(nn.Linear(POSE_DIM, width), nn.GELU(), nn.Linear(width, width)) if pose_token else None
        )
        # Types: readout, source, target, text, pose.
        self.type_embedding = nn.Parameter(torch.zeros(5, width))
        self.readout = nn.Parameter(torch.zeros(1, 1, width))
        nn.init.normal_(self.type_embedding, std=0.02)
        nn.init.normal_(self.readout, std=0.02)
        layer = nn.TransformerEncoderLayer(
            width,
            heads,
            dim_feedforward=2 * width,
            dropout=dropout,
            batch_first=True,
            norm_first=True,
            activation="gelu",
        )
        self.encoder = nn.TransformerEncoder(layer, layers, enable_nested_tensor=False)
        self.out_norm = nn.LayerNorm(width)

    def forward(self, src, src_keep, tgt, tgt_keep, text, pose=None) -> torch.Tensor:
        s = self.norm_src(src + self.src_from_tgt(src, tgt, tgt, key_padding_mask=~tgt_keep, need_weights=False)[0])
        t = self.norm_tgt(tgt + self.tgt_from_src(tgt, src, src, key_padding_mask=~src_keep, need_weights=False)[0])
        b = src.shape[0]
        te = self.type_embedding
        parts = [self.readout.expand(b, -1, -1) + te[0], s + te[1], t + te[2], (self.text_proj(text) + te[3])[:, None]]
        ones = src_keep.new_ones((b, 1))
        keeps = [ones, src_keep, tgt_keep, ones]
        if self.pose_proj is not None:
            parts.append((self.pose_proj(pose) + te[4])[:, None])
            keeps.append(ones)
        keep = torch.cat(keeps, dim=1)
        out = self.encoder(torch.cat(parts, dim=1), src_key_padding_mask=~keep)
        # The readout token alone varies little across inputs after one layer; a max-pool over
        # the kept tokens carries the geometry straight through.
        pooled = out[:, 1:].masked_fill(~keep[:, 1:, None], float("-inf")).amax(dim=1)
        return self.out_norm(out[:, 0] + pooled)


class InteractionModel(nn.Module):
    def __init__(self, config: ModelConfig, encoder: nn.Module, head: nn.Module, text_dim: int):
        super().__init__()
        self.config = config
        self.encoder = encoder
        self.head = head
        self.fusion = Fusion(
            config.width, config.heads, text_dim, config.fusion_layers, config.dropout, config.pose_features
        )
        self.register_buffer("cloud_scale", torch.ones(()))
        self.register_buffer("pos_mean", torch.zeros(3))
        self.register_buffer("pos_scale", torch.ones(()))

    def set_normalisation(self, cloud_scale: float, pos_mean, pos_scale: float) -> None:
        self.cloud_scale.fill_(float(cloud_scale))
        self.pos_mean.copy_(torch.as_tensor(pos_mean, dtype=self.pos_mean.dtype))
        self.pos_scale.fill_(float(pos_scale))

    def normalise_poses(self, vec9: torch.Tensor) -> torch.Tensor:
        return torch.cat([(vec9[..., :3] - self.pos_mean) / self.pos_scale, vec9[..., 3:]], dim=-1)

    def denormalise_poses(self, vec9: torch.Tensor) -> torch.Tensor:
        return torch.cat([vec9[..., :3] * self.pos_scale + self.pos_mean, vec9[..., 3:]], dim=-1)

    def context(
        self,
        source: torch.Tensor,
        target: torch.Tensor,
        text: torch.Tensor,
        source_pose: torch.Tensor | None = None,
        mask_ratio: float = 0.0,
        generator: torch.Generator | None = None,
    ) -> torch.Tensor:
        """H (B, width) from clouds (B, N, 3) in metres, text embeddings (B, T), source pose (B, 9)."""
        src, src_keep = self.encoder(source / self.cloud_scale, mask_ratio=mask_ratio, generator=generator)
        tgt, tgt_keep = self.encoder(target / self.cloud_scale, mask_ratio=mask_ratio, generator=generator)
        pose = None
        if self.config.pose_features:
            if source_pose is None:
                raise ValueError("this model was built with pose_features: it needs the source pose")
            pose = self.normalise_poses(source_pose)
        return self.fusion(src, src_keep, tgt, tgt_keep, text, pose)

    def loss(
        self, source, target, text, poses, source_pose=None, mask_ratio=0.0, generator=None
    ) -> dict[str, torch.Tensor]:
        """Loss terms for target poses (B, n, 9) in metres."""
        h = self.context(source, target, text, source_pose, mask_ratio, generator)
        return self.head.loss(h, self.normalise_poses(poses))

    @torch.no_grad()
    def predict(
        self, source, target, text, source_pose=None, samples: int = 1, generator: torch.Generator | None = None
    ) -> torch.Tensor:
        """(B, samples, n, 9) in metres, the most likely mode first."""
        h = self.context(source, target, text, source_pose)
        return self.denormalise_poses(self.head.predict(h, samples=samples, generator=generator))


@dataclass
class BuiltModel:
    model: InteractionModel
    text_encoder: Any  # a foci_core.parts.interfaces.TextEncoder
    resolved: dict[str, Any]  # part names (canonical) and their full parameters


# kind -> (canonical name, part): the model's parts as built elsewhere (the recipe's, which the
# policy uses), taken in place of building them again where the model's choice is theirs
GivenParts = Mapping[str, tuple[str, Any]]


def build_model(config: ModelConfig, registry: Registry | None = None, given: GivenParts | None = None) -> BuiltModel:
    """Resolve the parts by name through the registry and assemble the model (weights fresh).
    A part in `given` of the same name and parameters is used as it is, not built again."""
    registry = registry or get_registry()
    resolved: dict[str, Any] = {}
    parts = {}
    for kind in ("pointcloud_encoder", "text_encoder", "goal_head"):
        choice = getattr(config, kind)
        spec, _ = registry.resolve(kind, choice.name)
        part_config = registry.config_for(kind, choice.name, choice.params)
        name, part = (given or {}).get(kind, (None, None))
        same = name == spec.name and part.config.model_dump(mode="json") == part_config.model_dump(mode="json")
        parts[kind] = part if same else registry.build(kind, choice.name, part_config)
        resolved[kind] = {
            "name": spec.name,
            "params": part_config.model_dump(mode="json"),
            "distribution": spec.distribution,
            "version": spec.version,
        }
    text_encoder = parts["text_encoder"]
    encoder = parts["pointcloud_encoder"].build(config.width)
    head = parts["goal_head"].build(config.width, config.horizon)
    model = InteractionModel(config, encoder, head, text_encoder.dim)
    resolved["text_dim"] = int(text_encoder.dim)
    return BuiltModel(model, text_encoder, resolved)
