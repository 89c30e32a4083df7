"""Proximal policy optimisation over a batch of vectorised rollouts (DESIGN §6 settings)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch

from services.dynamics.policy import ActorCritic


@dataclass
class PPOConfig:
    gamma: float = 0.99
    lam: float = 0.95
    clip: float = 0.2
    epochs: int = 6
    minibatches: int = 4
    lr: float = 2e-4
    value_coef: float = 0.5
    entropy_coef: float = 0.0
    max_grad_norm: float = 1.0
    bound_coef: float = 10.0  # keeps the Gaussian mean inside the action bounds


@dataclass
class Rollout:
    """Arrays of shape (steps, envs, …) collected with the current policy."""

    obs: np.ndarray
    actions: np.ndarray
    logp: np.ndarray
    values: np.ndarray
    rewards: np.ndarray
    dones: np.ndarray  # episode ended after this step (termination or truncation)
    terminal: np.ndarray  # ended by failure (no bootstrap)
    last_values: np.ndarray  # value of the observation after the last step, per env
    next_values: np.ndarray  # value of the observation after each step (for truncation)


def advantages(r: Rollout, gamma: float, lam: float) -> tuple[np.ndarray, np.ndarray]:
    """GAE(λ) advantages and returns; truncated episodes bootstrap from their next value."""
    steps = r.rewards.shape[0]
    adv = np.zeros_like(r.rewards)
    last = np.zeros(r.rewards.shape[1], dtype=np.float64)
    for t in reversed(range(steps)):
        nxt = r.last_values if t == steps - 1 else r.values[t + 1]
        nxt = np.where(r.dones[t], r.next_values[t], nxt)
        nonterminal = 1.0 - r.terminal[t]
        delta = r.rewards[t] + gamma * nonterminal * nxt - r.values[t]
        last = delta + gamma * lam * (1.0 - r.dones[t]) * last
        adv[t] = last
    return adv, adv + r.values


def update(model: ActorCritic, opt: torch.optim.Optimizer, r: Rollout, cfg: PPOConfig,
           rng: np.random.Generator) -> dict[str, float]:
    """Several epochs of clipped-surrogate updates on one rollout."""
    adv, ret = advantages(r, cfg.gamma, cfg.lam)
    flat = lambda a: a.reshape(-1, *a.shape[2:])  # noqa: E731
    obs = torch.as_tensor(flat(r.obs), dtype=torch.float32)
    act = torch.as_tensor(flat(r.actions), dtype=torch.float32)
    old_logp = torch.as_tensor(flat(r.logp), dtype=torch.float32)
    adv_t = torch.as_tensor(flat(adv), dtype=torch.float32)
    adv_t = (adv_t - adv_t.mean()) / (adv_t.std() + 1e-8)
    ret_t = torch.as_tensor(flat(ret), dtype=torch.float32)
    n = obs.shape[0]
    size = n // cfg.minibatches
    stats = {"policy_loss": 0.0, "value_loss": 0.0, "approx_kl": 0.0, "clip_frac": 0.0}
    count = 0
    for _ in range(cfg.epochs):
        perm = rng.permutation(n)
        for k in range(cfg.minibatches):
            idx = torch.as_tensor(perm[k * size:(k + 1) * size])
            dist, value = model.distribution(obs[idx])
            logp = dist.log_prob(act[idx]).sum(-1)
            ratio = torch.exp(logp - old_logp[idx])
            a = adv_t[idx]
            pl = -torch.min(ratio * a, ratio.clamp(1 - cfg.clip, 1 + cfg.clip) * a).mean()
            vl = ((value - ret_t[idx]) ** 2).mean()
            bound = (dist.mean.abs() - 1.0).clamp(min=0).pow(2).mean()
            loss = (pl + cfg.value_coef * vl - cfg.entropy_coef * dist.entropy().mean()
                    + cfg.bound_coef * bound)
            opt.zero_grad()
            loss.backward()
            torch.nn.utils.clip_grad_norm_(model.parameters(), cfg.max_grad_norm)
            opt.step()
            with torch.no_grad():
                stats["policy_loss"] += pl.item()
                stats["value_loss"] += vl.item()
                stats["approx_kl"] += (old_logp[idx] - logp).mean().item()
                stats["clip_frac"] += ((ratio - 1).abs() > cfg.clip).float().mean().item()
            count += 1
    return {k: v / max(count, 1) for k, v in stats.items()}
