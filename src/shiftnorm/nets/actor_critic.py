"""DrQ-v2's actor and twin critic: each with its own Linear->LayerNorm->Tanh trunk, MLPs of 1024."""

from __future__ import annotations

import torch
from torch import nn

from shiftnorm.nets.init import drqv2_init


def mlp(in_dim: int, hidden_dim: int, out_dim: int) -> nn.Sequential:
    """Three linear layers with ReLU between (F.2: 3-layer MLP, no activation after the last)."""
    return nn.Sequential(
        nn.Linear(in_dim, hidden_dim),
        nn.ReLU(inplace=True),
        nn.Linear(hidden_dim, hidden_dim),
        nn.ReLU(inplace=True),
        nn.Linear(hidden_dim, out_dim),
    )


def layernorm_trunk(repr_dim: int, feature_dim: int) -> nn.Sequential:
    return nn.Sequential(nn.Linear(repr_dim, feature_dim), nn.LayerNorm(feature_dim), nn.Tanh())


VIEW_MIXING = ("features", "per_view_norm")


class BatchNormTrunk(nn.Sequential):
    """ShiftNorm's trunk (F.3): Linear -> BatchNorm1d -> tanh, BatchNorm instead of DrQ-v2's LayerNorm.

    Given K views of each observation, (K, B, repr_dim), it also mixes them (Theorem 2.2's expectation
    over shifted views, §2.4's "mixup the learned hidden state"); the paper does not say where:
    - ``features``: average the encoder features, then Linear and BatchNorm (BatchNorm's running
      statistics then describe view-averaged features, while acting feeds a single view);
    - ``per_view_norm``: Linear and BatchNorm on every view, then average before tanh (BatchNorm's
      running statistics describe single views, as acting sees them).
    Linear commutes with the average, so the two differ only in what BatchNorm normalizes.
    A (B, repr_dim) input (acting, or one view) is a plain Linear -> BatchNorm -> tanh.
    """

    def __init__(self, repr_dim: int, feature_dim: int, view_mixing: str = "features") -> None:
        if view_mixing not in VIEW_MIXING:
            raise ValueError(f"view_mixing={view_mixing!r}: allowed {' or '.join(map(repr, VIEW_MIXING))}")
        super().__init__(nn.Linear(repr_dim, feature_dim), nn.BatchNorm1d(feature_dim), nn.Tanh())
        self.view_mixing = view_mixing

    def forward(self, h: torch.Tensor) -> torch.Tensor:
        linear, norm, tanh = self
        if h.dim() == 2:
            return tanh(norm(linear(h)))
        if self.view_mixing == "features":
            return tanh(norm(linear(h.mean(dim=0))))
        views, batch = h.shape[:2]
        normalized = norm(linear(h.reshape(views * batch, -1)))
        return tanh(normalized.view(views, batch, -1).mean(dim=0))


class Actor(nn.Module):
    """Deterministic mean action tanh(pi(trunk(h))); exploration noise is added by the caller."""

    def __init__(
        self,
        repr_dim: int,
        action_dim: int,
        feature_dim: int,
        hidden_dim: int,
        trunk: nn.Module | None = None,
    ):
        super().__init__()
        self.trunk = trunk if trunk is not None else layernorm_trunk(repr_dim, feature_dim)
        self.policy = mlp(feature_dim, hidden_dim, action_dim)
        self.apply(drqv2_init)

    def forward(self, h: torch.Tensor) -> torch.Tensor:
        return torch.tanh(self.policy(self.trunk(h)))


class Critic(nn.Module):
    """Clipped double Q: two Q heads on a shared trunk of the encoder features."""

    def __init__(
        self,
        repr_dim: int,
        action_dim: int,
        feature_dim: int,
        hidden_dim: int,
        trunk: nn.Module | None = None,
    ):
        super().__init__()
        self.trunk = trunk if trunk is not None else layernorm_trunk(repr_dim, feature_dim)
        self.q1 = mlp(feature_dim + action_dim, hidden_dim, 1)
        self.q2 = mlp(feature_dim + action_dim, hidden_dim, 1)
        self.apply(drqv2_init)

    def forward(self, h: torch.Tensor, action: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        return self.heads(self.trunk(h), action)

    def heads(self, features: torch.Tensor, action: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Q1, Q2 from trunk features (for callers that also use the features themselves)."""
        x = torch.cat([features, action], dim=-1)
        return self.q1(x), self.q2(x)


class GaussianActor(nn.Module):
    """SAC's actor (SAC-AE / DrQ): a diagonal Gaussian over pre-tanh actions, from its own trunk.

    Returns the mean ``mu`` and ``log_std``; the raw log-std passes through tanh and is rescaled
    into ``log_std_bounds``, as in SAC-AE and DrQ. Squashing and log-probabilities are the caller's.
    """

    def __init__(
        self,
        repr_dim: int,
        action_dim: int,
        feature_dim: int,
        hidden_dim: int,
        log_std_bounds: tuple[float, float],
        trunk: nn.Module | None = None,
    ):
        super().__init__()
        self.trunk = trunk if trunk is not None else layernorm_trunk(repr_dim, feature_dim)
        self.policy = mlp(feature_dim, hidden_dim, 2 * action_dim)
        self.log_std_min, self.log_std_max = (float(b) for b in log_std_bounds)
        self.apply(drqv2_init)

    def forward(self, h: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        mu, log_std = self.policy(self.trunk(h)).chunk(2, dim=-1)
        log_std = self.log_std_min + 0.5 * (self.log_std_max - self.log_std_min) * (torch.tanh(log_std) + 1.0)
        return mu, log_std
