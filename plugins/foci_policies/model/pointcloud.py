"""Point-cloud token encoders: PointNet++ set abstraction and a Point-MAE-style masked PointNet.

Both map (B, N, 3) clouds (already in normalised units) to K tokens of width D, one per local
cluster, plus a keep mask. At training time a fraction of the tokens is masked out: the fusion
layers then ignore them (key-padding), which is how the paper drops cluster tokens.
"""

from __future__ import annotations

import abc

import torch
from torch import nn

from foci_core.parts.interfaces import PointCloudEncoder

from .config import MaskedPointNetConfig, PointNet2Config


def farthest_point_sample(points: torch.Tensor, k: int) -> torch.Tensor:
    """(B, N, 3) -> (B, k) indices. Starts at the point farthest from the centroid, so the
    result does not depend on the order of the points."""
    b, n, _ = points.shape
    k = min(k, n)
    centroid = points.mean(dim=1, keepdim=True)
    current = ((points - centroid) ** 2).sum(-1).argmax(dim=1)
    nearest = torch.full((b, n), float("inf"), dtype=points.dtype, device=points.device)
    chosen = torch.empty((b, k), dtype=torch.long, device=points.device)
    rows = torch.arange(b, device=points.device)
    for i in range(k):
        chosen[:, i] = current
        d = ((points - points[rows, current][:, None, :]) ** 2).sum(-1)
        nearest = torch.minimum(nearest, d)
        current = nearest.argmax(dim=1)
    return chosen


def gather(points: torch.Tensor, idx: torch.Tensor) -> torch.Tensor:
    """points (B, N, C), idx (B, ...) -> (B, ..., C)."""
    b = points.shape[0]
    flat = idx.reshape(b, -1)
    out = torch.gather(points, 1, flat[..., None].expand(-1, -1, points.shape[-1]))
    return out.reshape(*idx.shape, points.shape[-1])


def knn_groups(points: torch.Tensor, centres: torch.Tensor, size: int) -> tuple[torch.Tensor, torch.Tensor]:
    """Indices (B, K, size) of each centre's nearest points, and their squared distances."""
    d = torch.cdist(centres, points) ** 2
    size = min(size, points.shape[1])
    dist, idx = d.topk(size, dim=-1, largest=False)
    return idx, dist


def ball_groups(points: torch.Tensor, centres: torch.Tensor, size: int, radius: float) -> torch.Tensor:
    """Ball query: up to `size` points within `radius` of each centre; slots without a point in
    the ball repeat the nearest one (the centre itself is always in its ball)."""
    idx, dist = knn_groups(points, centres, size)
    outside = dist > radius * radius
    return torch.where(outside, idx[..., :1].expand_as(idx), idx)


def random_keep_mask(
    batch: int, tokens: int, ratio: float, generator: torch.Generator | None, device: torch.device
) -> torch.Tensor:
    """(B, K) bool: True for kept tokens; exactly floor(K * ratio) dropped per row, at least one kept."""
    drop = min(int(tokens * ratio), tokens - 1)
    keep = torch.ones((batch, tokens), dtype=torch.bool, device=device)
    if drop <= 0:
        return keep
    scores = torch.rand((batch, tokens), generator=generator, device=device)
    dropped = scores.argsort(dim=1)[:, :drop]
    keep.scatter_(1, dropped, False)
    return keep


def mlp(sizes: list[int], last_activation: bool = True) -> nn.Sequential:
    # No normalisation layers: per-point MLPs run on B*K*S points, and a LayerNorm there costs
    # as much as the matrix products on a CPU.
    layers: list[nn.Module] = []
    for i in range(len(sizes) - 1):
        layers.append(nn.Linear(sizes[i], sizes[i + 1]))
        if i < len(sizes) - 2 or last_activation:
            layers.append(nn.ReLU())
    return nn.Sequential(*layers)


class _TokenEncoder(nn.Module, abc.ABC):
    """Shared frame: centres by FPS, grouping (subclass), per-group feature, centre embedding."""

    def __init__(self, num_tokens: int, width: int):
        super().__init__()
        self.num_tokens = num_tokens
        self.width = width
        # Groups are expressed relative to their centre, so where the centre lies is added back.
        self.centre_embedding = mlp([3, width, width], last_activation=False)

    @abc.abstractmethod
    def group(self, points: torch.Tensor, centres: torch.Tensor) -> torch.Tensor:
        """(B, K, S) indices of the points gathered around each centre."""

    @abc.abstractmethod
    def group_feature(self, local: torch.Tensor) -> torch.Tensor:
        """(B, K, S, 3) centred groups -> (B, K, width) features."""

    def forward(
        self, points: torch.Tensor, mask_ratio: float = 0.0, generator: torch.Generator | None = None
    ) -> tuple[torch.Tensor, torch.Tensor]:
        centre_idx = farthest_point_sample(points, self.num_tokens)
        centres = gather(points, centre_idx)
        groups = gather(points, self.group(points, centres))  # (B, K, S, 3)
        local = groups - centres[:, :, None, :]
        tokens = self.group_feature(local) + self.centre_embedding(centres)
        keep = random_keep_mask(
            points.shape[0], tokens.shape[1], mask_ratio if self.training else 0.0, generator, points.device
        )
        return tokens, keep


class PointNet2Module(_TokenEncoder):
    def __init__(self, config: PointNet2Config, width: int):
        super().__init__(config.num_tokens, width)
        self.config = config
        self.shared = mlp([3, *config.hidden, width])

    def group(self, points, centres):
        if self.config.grouping == "ball":
            return ball_groups(points, centres, self.config.group_size, self.config.radius)
        return knn_groups(points, centres, self.config.group_size)[0]

    def group_feature(self, local):
        if self.config.grouping == "ball":
            local = local / self.config.radius  # PointNet++ normalises offsets by the radius
        return self.shared(local).amax(dim=2)


class MaskedPointNetModule(_TokenEncoder):
    def __init__(self, config: MaskedPointNetConfig, width: int):
        super().__init__(config.num_tokens, width)
        self.config = config
        h = config.hidden
        self.first = mlp([3, h, 2 * h])
        # Second stage sees each point's feature beside the group's pooled feature.
        self.second = mlp([4 * h, 4 * h, width], last_activation=False)

    def group(self, points, centres):
        return knn_groups(points, centres, self.config.group_size)[0]

    def group_feature(self, local):
        f = self.first(local)
        pooled = f.amax(dim=2, keepdim=True).expand_as(f)
        return self.second(torch.cat([f, pooled], dim=-1)).amax(dim=2)


class PointNet2Encoder(PointCloudEncoder):
    """PointNet++ set abstraction: FPS to K centres, ball-query groups, shared MLP, max-pool."""

    config_class = PointNet2Config

    def build(self, width: int) -> nn.Module:
        return PointNet2Module(self.config, width)


class MaskedPointNetEncoder(PointCloudEncoder):
    """Point-MAE-style grouping (FPS + kNN groups of 64) with a mini-PointNet per group."""

    config_class = MaskedPointNetConfig

    def build(self, width: int) -> nn.Module:
        return MaskedPointNetModule(self.config, width)
