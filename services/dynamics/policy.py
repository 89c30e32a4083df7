"""DynamicsNet: the actor-critic MLP of the PPO policy (observation → residual PD targets)."""

from __future__ import annotations

import torch
from torch import nn


class RunningNorm(nn.Module):
    """Running mean / variance of observations (updated during rollouts, frozen at inference)."""

    def __init__(self, dim: int, clip: float = 5.0) -> None:
        super().__init__()
        self.clip = clip
        self.register_buffer("mean", torch.zeros(dim))
        self.register_buffer("var", torch.ones(dim))
        self.register_buffer("count", torch.tensor(1e-4))

    @torch.no_grad()
    def update(self, x: torch.Tensor) -> None:
        n = x.shape[0]
        m, v = x.mean(0), x.var(0, unbiased=False)
        tot = self.count + n
        delta = m - self.mean
        self.mean += delta * n / tot
        self.var = (self.var * self.count + v * n + delta ** 2 * self.count * n / tot) / tot
        self.count = tot

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return ((x - self.mean) / torch.sqrt(self.var + 1e-8)).clamp(-self.clip, self.clip)


def mlp(sizes: list[int], act: type[nn.Module] = nn.SiLU) -> nn.Sequential:
    layers: list[nn.Module] = []
    for i in range(len(sizes) - 1):
        layers.append(nn.Linear(sizes[i], sizes[i + 1]))
        if i < len(sizes) - 2:
            layers.append(act())
    return nn.Sequential(*layers)


class ActorCritic(nn.Module):
    """Gaussian policy over normalised residual actions in [-1, 1] and a value function.

    The PD target of hinge k is θ*_k = θ_est,k + max_residual · clip(a_k, −1, 1).
    """

    def __init__(self, obs_dim: int, act_dim: int, hidden: tuple[int, ...] = (512, 256),
                 init_log_std: float = -1.6, max_residual: float = 0.5, map_dim: int = 0,
                 map_features: int = 16) -> None:
        super().__init__()
        self.config = {"obs_dim": obs_dim, "act_dim": act_dim, "hidden": list(hidden),
                       "init_log_std": init_log_std, "max_residual": max_residual,
                       "map_dim": map_dim, "map_features": map_features}
        self.max_residual = max_residual
        self.map_dim = map_dim
        self.norm = RunningNorm(obs_dim)
        # The height map (the last map_dim entries) goes through a small encoder first, so
        # the 625 samples cost the MLPs 16 inputs.
        self.map_encoder = (nn.Sequential(nn.Linear(map_dim, map_features), nn.SiLU())
                            if map_dim else None)
        body = obs_dim - map_dim + (map_features if map_dim else 0)
        self.actor = mlp([body, *hidden, act_dim])
        self.critic = mlp([body, *hidden, 1])
        self.log_std = nn.Parameter(torch.full((act_dim,), init_log_std))
        with torch.no_grad():  # start at the zero residual: plain PD tracking of the estimate
            self.actor[-1].weight.mul_(0.01)
            self.actor[-1].bias.zero_()

    @torch.no_grad()
    def zero_mean(self) -> None:
        """Zero the actor's output layer, so the mean action is exactly 0 for every
        observation (the untrained policy is its base); its gradients are not zero, so it
        still learns."""
        self.actor[-1].weight.zero_()
        self.actor[-1].bias.zero_()

    def _features(self, obs: torch.Tensor) -> torch.Tensor:
        z = self.norm(obs)
        if self.map_encoder is not None:
            z = torch.cat([z[..., :-self.map_dim], self.map_encoder(z[..., -self.map_dim:])], -1)
        return z

    def distribution(self, obs: torch.Tensor) -> tuple[torch.distributions.Normal, torch.Tensor]:
        z = self._features(obs)
        mean = self.actor(z)
        std = self.log_std.clamp(-5.0, 0.5).exp().expand_as(mean)
        return torch.distributions.Normal(mean, std), self.critic(z).squeeze(-1)

    @torch.no_grad()
    def act(self, obs: torch.Tensor, deterministic: bool = False
            ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """Sample (or take the mean) action; returns action, log-prob, value."""
        dist, value = self.distribution(obs)
        a = dist.mean if deterministic else dist.sample()
        return a, dist.log_prob(a).sum(-1), value

    @torch.inference_mode()
    def mean_residual(self, obs: torch.Tensor) -> torch.Tensor:
        """The deterministic policy's hinge target offsets (rad): the actor's mean only (no
        critic, no distribution), for inference."""
        return self.residual(self.actor(self._features(obs)))

    def residual(self, action: torch.Tensor) -> torch.Tensor:
        """Normalised action → hinge target offsets (rad)."""
        return self.max_residual * action.clamp(-1.0, 1.0)
