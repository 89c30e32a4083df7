"""AMP: a discriminator on short windows of motion tells reference motion from simulation.

Per-frame features (DESIGN §6): root height, root rotation without its heading (6D), root
linear and angular velocity in the heading frame, hinge angles and velocities, and the
ankle and wrist positions relative to the root in the heading frame. A sample is WINDOW
consecutive frames. Least-squares GAN targets (real +1, fake −1) with a gradient penalty on
real samples; reward max(0, 1 − ¼(d − 1)²); probability of "real" = clip((d + 1) / 2, 0, 1).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np
import torch
from torch import nn

from services.body import rotations as rot
from services.dynamics.policy import RunningNorm, mlp

if TYPE_CHECKING:
    from services.dynamics.reference import Reference

WINDOW = 10
KEY_BODIES = (7, 8, 20, 21)  # ankles, wrists
FRAME_DIM = 1 + 6 + 3 + 3 + 69 + 69 + 3 * len(KEY_BODIES)
GRAD_PENALTY = 5.0


def frame_features(root_pos: np.ndarray, root_quat: np.ndarray, root_lin_vel: np.ndarray,
                   root_ang_vel: np.ndarray, hinge_pos: np.ndarray, hinge_vel: np.ndarray,
                   body_pos: np.ndarray) -> np.ndarray:
    """AMP features (…, FRAME_DIM) from world-frame root state, hinges and body positions.

    root_ang_vel is in the world frame; body_pos (…, 24, 3) global.
    """
    hq = rot.heading_quat(root_quat)
    hinv = rot.quat_conj(hq)
    local_root = rot.quat_mul(hinv, root_quat)
    lin = rot.quat_apply(hinv, root_lin_vel)
    ang = rot.quat_apply(hinv, root_ang_vel)
    rel = body_pos[..., list(KEY_BODIES), :] - root_pos[..., None, :]
    rel = rot.quat_apply(np.broadcast_to(hinv[..., None, :], (*rel.shape[:-1], 4)), rel)
    return np.concatenate([
        root_pos[..., 2:3], rot.quat_to_6d(local_root), lin, ang, hinge_pos, 0.1 * hinge_vel,
        rel.reshape(*rel.shape[:-2], -1),
    ], axis=-1).astype(np.float32)


def windows(frames: np.ndarray) -> np.ndarray:
    """All WINDOW-long windows (N−WINDOW+1, WINDOW·FRAME_DIM) of a (N, FRAME_DIM) sequence."""
    n = frames.shape[0] - WINDOW + 1
    if n <= 0:
        return np.zeros((0, WINDOW * frames.shape[1]), np.float32)
    idx = np.arange(n)[:, None] + np.arange(WINDOW)[None]
    return frames[idx].reshape(n, -1)


class Discriminator(nn.Module):
    """Scores a window of motion: +1 reference-like, −1 simulation-like."""

    def __init__(self, hidden: tuple[int, ...] = (512, 256)) -> None:
        super().__init__()
        dim = WINDOW * FRAME_DIM
        self.config = {"hidden": list(hidden)}
        self.norm = RunningNorm(dim)
        self.net = mlp([dim, *hidden, 1], act=nn.ReLU)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.net(self.norm(x)).squeeze(-1)

    def loss(self, real: torch.Tensor, fake: torch.Tensor) -> tuple[torch.Tensor, dict]:
        """LSGAN loss with a gradient penalty on the real samples."""
        real = real.detach().requires_grad_(True)
        d_real = self(real)
        d_fake = self(fake.detach())
        ls = 0.5 * ((d_real - 1) ** 2).mean() + 0.5 * ((d_fake + 1) ** 2).mean()
        grad = torch.autograd.grad(d_real.sum(), real, create_graph=True)[0]
        gp = (grad ** 2).sum(-1).mean()
        acc = 0.5 * ((d_real > 0).float().mean() + (d_fake < 0).float().mean())
        return ls + GRAD_PENALTY * gp, {"disc_loss": ls.item(), "disc_gp": gp.item(),
                                        "disc_acc": acc.item()}

    @torch.no_grad()
    def reward(self, x: torch.Tensor) -> torch.Tensor:
        d = self(x)
        return (1 - 0.25 * (d - 1) ** 2).clamp(min=0.0)

    @torch.no_grad()
    def probability(self, x: torch.Tensor) -> torch.Tensor:
        """Probability that the window is reference motion (for fall detection)."""
        return ((self(x) + 1) / 2).clamp(0.0, 1.0)


class RealMotion:
    """Windows of reference (truth) motion: the discriminator's positive samples."""

    def __init__(self, refs: list[Reference], rng: np.random.Generator) -> None:
        self.frames = [r.amp_frames() for r in refs]
        self.rng = rng
        lens = np.array([max(f.shape[0] - WINDOW + 1, 0) for f in self.frames], float)
        self.p = lens / lens.sum()

    def sample(self, n: int) -> np.ndarray:
        refs = self.rng.choice(len(self.frames), size=n, p=self.p)
        out = []
        for i in refs:
            f = self.frames[i]
            a = int(self.rng.integers(0, f.shape[0] - WINDOW + 1))
            out.append(f[a:a + WINDOW].reshape(-1))
        return np.stack(out)
