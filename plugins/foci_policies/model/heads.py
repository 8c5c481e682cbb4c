"""Goal heads: the two-stage GMM head (goal distribution, then a goal-conditioned decoder) and
the one-stage regression ablation.

Poses are 9-vectors, xyz + 6D rotation, with the translation already normalised by the model.
Each module has `loss(h, target) -> {term: scalar, ..., "total": scalar}` with target (B, n, 9),
and `predict(h, samples, generator) -> (B, samples, n, 9)`, the most likely mode first.
"""

from __future__ import annotations

import math

import torch
from torch import nn

from foci_core.geometry.se3_torch import matrix_to_rot6d, rot6d_to_matrix
from foci_core.parts.interfaces import GoalHead

from .config import GMMHeadConfig, OneStageHeadConfig

POSE_DIM = 9


def _mlp(inp: int, hidden: int, out: int) -> nn.Sequential:
    return nn.Sequential(
        nn.Linear(inp, hidden), nn.GELU(), nn.Linear(hidden, hidden), nn.GELU(), nn.Linear(hidden, out)
    )


def pose_l1(pred: torch.Tensor, target: torch.Tensor, rotation_weight: float) -> torch.Tensor:
    """Mean over batch and poses of L1(translation) + lambda * L1(6D rotation), per coordinate."""
    t = (pred[..., :3] - target[..., :3]).abs().mean(-1)
    r = (pred[..., 3:] - target[..., 3:]).abs().mean(-1)
    return (t + rotation_weight * r).mean()


def orthonormal6d(vec: torch.Tensor) -> torch.Tensor:
    """The same 9-vector with its 6D part replaced by the nearest valid rotation's (Gram-Schmidt)."""
    return torch.cat([vec[..., :3], matrix_to_rot6d(rot6d_to_matrix(vec[..., 3:]))], dim=-1)


def gmm_log_prob(x: torch.Tensor, log_pi: torch.Tensor, mu: torch.Tensor, std: torch.Tensor) -> torch.Tensor:
    """log sum_m pi_m N(x | mu_m, diag(std_m^2)); x (B, D), log_pi (B, M), mu/std (B, M, D)."""
    z = (x[:, None, :] - mu) / std
    log_normal = -0.5 * (z * z).sum(-1) - torch.log(std).sum(-1) - 0.5 * x.shape[-1] * math.log(2 * math.pi)
    return torch.logsumexp(log_pi + log_normal, dim=-1)


class GMMHeadModule(nn.Module):
    def __init__(self, config: GMMHeadConfig, context_dim: int, horizon: int):
        super().__init__()
        self.config = config
        self.horizon = horizon
        m = config.components
        # The weights get their own network: sharing hidden features with the means lets the
        # larger mean gradients shape them, and the weights then stay at the goals' marginal.
        self.weight_net = _mlp(context_dim, config.hidden, m)
        # Means are a shared mean plus one offset per component: every component then follows
        # the shared geometry-dependent part from the start, and none is left far from all data
        # (such a component would never get responsibility, hence never a gradient).
        std_outputs = POSE_DIM if config.covariance == "tied" else m * POSE_DIM
        self.goal_net = _mlp(context_dim, config.hidden, POSE_DIM + m * POSE_DIM + std_outputs)
        self.decoder = _mlp(context_dim + POSE_DIM, config.hidden, (horizon - 1) * POSE_DIM) if horizon > 1 else None
        self._spread_components()

    @torch.no_grad()
    def _spread_components(self) -> None:
        # Components that start alike get the same responsibilities, and one of them wins every
        # sample (mode collapse). Start the offsets apart, with weights small enough that the
        # context first shifts them only slightly.
        m = self.config.components
        last = self.goal_net[-1]
        last.weight.mul_(0.1)
        last.bias[:POSE_DIM].zero_()
        last.bias[POSE_DIM : POSE_DIM + m * POSE_DIM].normal_(0.0, 0.1)
        last.bias[POSE_DIM + m * POSE_DIM :].zero_()  # std starts half-way between its bounds
        self.weight_net[-1].weight.mul_(0.1)
        self.weight_net[-1].bias.zero_()

    def mixture(self, h: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """(log_pi (B, M), mu (B, M, 9), std (B, M, 9))."""
        m = self.config.components
        logits = self.weight_net(h)
        out = self.goal_net(h)
        shared = out[:, None, :POSE_DIM]
        mu = shared + out[:, POSE_DIM : POSE_DIM + m * POSE_DIM].reshape(-1, m, POSE_DIM)
        raw_std = out[:, POSE_DIM + m * POSE_DIM :].reshape(out.shape[0], -1, POSE_DIM).expand(-1, m, -1)
        lo, hi = self.config.min_std, self.config.max_std
        std = lo + (hi - lo) * torch.sigmoid(raw_std)
        return torch.log_softmax(logits, dim=-1), mu, std

    def decode(self, h: torch.Tensor, goal: torch.Tensor) -> torch.Tensor:
        """Intermediate poses (B, n-1, 9) given the goal (B, 9)."""
        if self.decoder is None:
            return goal.new_zeros((goal.shape[0], 0, POSE_DIM))
        return self.decoder(torch.cat([h, goal], dim=-1)).reshape(-1, self.horizon - 1, POSE_DIM)

    def loss(self, h: torch.Tensor, target: torch.Tensor) -> dict[str, torch.Tensor]:
        goal = target[:, -1]
        log_pi, mu, std = self.mixture(h)
        nll = -gmm_log_prob(goal, log_pi, mu, std).mean()
        # Teacher forcing: the decoder learns from the true goal, not a sampled one.
        if self.decoder is not None:
            traj = pose_l1(self.decode(h, goal), target[:, :-1], self.config.rotation_weight)
        else:
            traj = nll.new_zeros(())
        return {"goal": nll, "traj": traj, "total": nll + traj}

    def predict(self, h: torch.Tensor, samples: int = 1, generator: torch.Generator | None = None) -> torch.Tensor:
        log_pi, mu, std = self.mixture(h)
        b = h.shape[0]
        rows = torch.arange(b, device=h.device)
        goals = [mu[rows, log_pi.argmax(-1)]]
        if samples > 1:
            k = samples - 1
            comp = torch.multinomial(log_pi.exp(), k, replacement=True, generator=generator)  # (B, k)
            noise = torch.randn((b, k, POSE_DIM), generator=generator, device=h.device, dtype=h.dtype)
            picked_mu = torch.gather(mu, 1, comp[..., None].expand(-1, -1, POSE_DIM))
            picked_std = torch.gather(std, 1, comp[..., None].expand(-1, -1, POSE_DIM))
            goals.extend((picked_mu + noise * picked_std).unbind(1))
        goal = orthonormal6d(torch.stack(goals, dim=1))  # (B, S, 9)
        flat_h = h[:, None, :].expand(-1, samples, -1).reshape(b * samples, -1)
        inter = self.decode(flat_h, goal.reshape(b * samples, POSE_DIM)).reshape(b, samples, -1, POSE_DIM)
        return torch.cat([inter, goal[:, :, None, :]], dim=2)


class OneStageHeadModule(nn.Module):
    def __init__(self, config: OneStageHeadConfig, context_dim: int, horizon: int):
        super().__init__()
        self.config = config
        self.horizon = horizon
        self.net = _mlp(context_dim, config.hidden, horizon * POSE_DIM)

    def forward(self, h: torch.Tensor) -> torch.Tensor:
        return self.net(h).reshape(-1, self.horizon, POSE_DIM)

    def loss(self, h: torch.Tensor, target: torch.Tensor) -> dict[str, torch.Tensor]:
        traj = pose_l1(self(h), target, self.config.rotation_weight)
        return {"traj": traj, "total": traj}

    def predict(self, h: torch.Tensor, samples: int = 1, generator: torch.Generator | None = None) -> torch.Tensor:
        # Deterministic: every "sample" is the same regression output.
        return self(h)[:, None].expand(-1, samples, -1, -1)


class GMMGoalHead(GoalHead):
    """Two-stage: GMM over the goal pose (NLL), then a goal-conditioned decoder (L1)."""

    config_class = GMMHeadConfig

    def build(self, context_dim: int, horizon: int) -> nn.Module:
        return GMMHeadModule(self.config, context_dim, horizon)


class OneStageGoalHead(GoalHead):
    """One-stage ablation: regress all n relative poses directly (L1)."""

    config_class = OneStageHeadConfig

    def build(self, context_dim: int, horizon: int) -> nn.Module:
        return OneStageHeadModule(self.config, context_dim, horizon)
