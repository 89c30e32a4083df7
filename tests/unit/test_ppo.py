"""PPO pieces: GAE against a hand computation; an update moves the policy toward
positive-advantage actions; the AMP discriminator learns to separate two distributions."""

import numpy as np
import torch

from services.dynamics.amp import FRAME_DIM, WINDOW, Discriminator, windows
from services.dynamics.policy import ActorCritic
from services.dynamics.ppo import PPOConfig, Rollout, advantages, update


def _rollout(steps=3, envs=1, **kw):
    base = dict(obs=np.zeros((steps, envs, 4)), actions=np.zeros((steps, envs, 2)),
                logp=np.zeros((steps, envs)), values=np.zeros((steps, envs)),
                rewards=np.ones((steps, envs)), dones=np.zeros((steps, envs)),
                terminal=np.zeros((steps, envs)), last_values=np.zeros(envs),
                next_values=np.zeros((steps, envs)))
    base.update(kw)
    return Rollout(**base)


def test_gae_matches_hand_computation():
    g, lam = 0.9, 0.5
    r = _rollout(values=np.array([[0.5], [0.2], [0.1]]), last_values=np.array([1.0]))
    adv, ret = advantages(r, g, lam)
    d2 = 1 + g * 1.0 - 0.1
    d1 = 1 + g * 0.1 - 0.2
    d0 = 1 + g * 0.2 - 0.5
    expect = [d0 + g * lam * (d1 + g * lam * d2), d1 + g * lam * d2, d2]
    assert np.allclose(adv[:, 0], expect)
    assert np.allclose(ret, adv + r.values)


def test_gae_terminal_does_not_bootstrap_and_truncation_does():
    r = _rollout(steps=1, dones=np.ones((1, 1)), terminal=np.ones((1, 1)),
                 next_values=np.full((1, 1), 5.0), last_values=np.array([9.0]))
    assert np.allclose(advantages(r, 0.9, 0.95)[0], 1.0)
    r.terminal[:] = 0  # truncated: bootstraps from next_values, not last_values
    assert np.allclose(advantages(r, 0.9, 0.95)[0], 1.0 + 0.9 * 5.0)


def test_update_favours_positive_advantage_actions():
    torch.manual_seed(0)
    model = ActorCritic(4, 2, hidden=(16,))
    rng = np.random.default_rng(0)
    obs = rng.normal(size=(64, 1, 4))
    act = rng.normal(size=(64, 1, 2)) * 0.2
    with torch.no_grad():
        dist, v = model.distribution(torch.as_tensor(obs[:, 0], dtype=torch.float32))
        logp = dist.log_prob(torch.as_tensor(act[:, 0], dtype=torch.float32)).sum(-1)
    reward = (act[:, 0, 0] > 0).astype(float)[:, None]  # first action positive is good
    r = _rollout(steps=64, obs=obs, actions=act, logp=logp.numpy()[:, None],
                 values=v.numpy()[:, None], rewards=reward, dones=np.ones((64, 1)),
                 terminal=np.ones((64, 1)))
    before = model.actor(model.norm(torch.as_tensor(obs[:, 0], dtype=torch.float32)))[:, 0]
    update(model, torch.optim.Adam(model.parameters(), lr=3e-3), r,
           PPOConfig(epochs=10, minibatches=2), rng)
    after = model.actor(model.norm(torch.as_tensor(obs[:, 0], dtype=torch.float32)))[:, 0]
    assert after.mean() > before.mean()


def test_discriminator_separates_real_from_fake():
    torch.manual_seed(0)
    rng = np.random.default_rng(0)
    real = windows(rng.normal(0.5, 0.1, size=(200, FRAME_DIM)).astype(np.float32))
    fake = windows(rng.normal(-0.5, 0.1, size=(200, FRAME_DIM)).astype(np.float32))
    assert real.shape == (200 - WINDOW + 1, WINDOW * FRAME_DIM)
    d = Discriminator(hidden=(32,))
    d.norm.update(torch.as_tensor(np.concatenate([real, fake])))
    opt = torch.optim.Adam(d.parameters(), lr=1e-3)
    for _ in range(30):
        loss, stats = d.loss(torch.as_tensor(real), torch.as_tensor(fake))
        opt.zero_grad()
        loss.backward()
        opt.step()
    assert stats["disc_acc"] > 0.95
    assert d.probability(torch.as_tensor(real)).mean() > d.probability(torch.as_tensor(fake)).mean()
    assert (d.reward(torch.as_tensor(real)) >= 0).all()
