"""Training episodes on the whole-body QP base (dynamics/wbc_env.py): a zero action is the
zero-residual base exactly, the action's scaling and bounds, and TrackingEnv's contract."""

from __future__ import annotations

import numpy as np
import pytest

from services.dynamics.contact_plan import build_plan
from services.dynamics.env import OBS_DIM, HumanoidEnv
from services.dynamics.reference import Reference
from services.dynamics.tracking import TrackingConfig, TrackingEnv, amp_features
from services.dynamics.wbc import WholeBodyController
from services.dynamics.wbc_config import ACTION_DIM, ZERO_RESIDUAL
from services.dynamics.wbc_env import (
    QP_BOUNDS,
    ResidualBounds,
    WbcTrackingEnv,
    make_wbc_env,
    qp_start_state,
)
from services.motion.procedural import generate_motion

START, STEPS = 30, 40
# the trainer's episode settings (an oracle reference's estimate starts at the origin, its
# truth elsewhere: the drift-free distance)
TRAINING = TrackingConfig(anchor_xy=True, fall_distance=1.0, min_root_height=0.5,
                          episode_frames=STEPS + 1)


@pytest.fixture(scope="module")
def walk() -> Reference:
    return Reference.from_motion(generate_motion(11, 2.0), name="walk")


def _base_states(ref: Reference, start: int, steps: int) -> list[np.ndarray]:
    """qpos after each step of the controller alone, zero residual, from `qp_start_state`."""
    env = HumanoidEnv(ref.height_m, ref.mass_kg, actuation="motor", rigid_sole=True)
    ctrl = WholeBodyController(env.model, env.data, env.spec, control_dt=env.control_dt)
    plan = build_plan(ref)
    qpos, qvel = qp_start_state(ref, start)
    env.reset(None, qpos=qpos, qvel=qvel, on_floor=True)
    ctrl.reset(plan, start)
    out = []
    for t in range(start + 1, start + 1 + steps):
        out.append(env.step_wbc(lambda t=t: ctrl.command(plan, t, ZERO_RESIDUAL)).state.qpos)
    return out


def _episode(env: WbcTrackingEnv, action: np.ndarray, steps: int) -> list[np.ndarray]:
    env.reset(0, START)
    out = []
    for _ in range(steps):
        _, _, terminated, _, _ = env.step(action)
        assert not terminated
        out.append(env.env.sim_state().qpos)
    return out


def test_a_zero_action_is_the_zero_residual_base_exactly(walk):
    env = WbcTrackingEnv([walk], config=TRAINING)
    want = _base_states(walk, START, STEPS)
    got = _episode(env, np.zeros(ACTION_DIM), STEPS)
    for k, (a, b) in enumerate(zip(got, want, strict=True)):
        assert np.array_equal(a, b), f"step {k + 1}"
    # the comparison tells a residual apart: a posture offset moves the humanoid
    bent = np.zeros(ACTION_DIM)
    bent[7:] = 1.0
    other = _episode(env, bent, STEPS)
    assert np.abs(other[-1] - want[-1]).max() > 0.01
    # a second episode on the same reference reuses its controller and starts afresh
    assert len(env._controllers) == 1
    assert all(np.array_equal(a, b) for a, b in
               zip(_episode(env, np.zeros(ACTION_DIM), 5), want[:5], strict=True))


def test_the_action_is_scaled_to_the_bounds_and_clipped():
    r = QP_BOUNDS.residual(np.ones(ACTION_DIM))
    assert np.array_equal(r.root, np.full(3, 0.05))
    assert np.array_equal(r.landing, np.full((2, 2), 0.10))
    assert np.array_equal(r.posture, np.full(69, 0.15))
    a = np.linspace(-3.0, 3.0, ACTION_DIM)
    assert np.array_equal(QP_BOUNDS.residual(a).posture,
                          QP_BOUNDS.residual(np.clip(a, -1, 1)).posture)
    assert np.abs(QP_BOUNDS.residual(a).posture).max() == pytest.approx(0.15)
    with pytest.raises(ValueError, match=r"shape \(69,\)"):
        QP_BOUNDS.residual(np.zeros(69))
    with pytest.raises(ValueError, match="NaN"):
        QP_BOUNDS.residual(np.full(ACTION_DIM, np.nan))
    assert ResidualBounds.from_dict(QP_BOUNDS.as_dict()) == QP_BOUNDS
    with pytest.raises(ValueError, match="lack posture"):
        ResidualBounds.from_dict({"root": 0.05, "landing": 0.1})
    with pytest.raises(ValueError, match="root=-1"):
        ResidualBounds(root=-1.0)


def test_observation_info_and_termination_are_tracking_envs(walk):
    env = make_wbc_env(1, [walk, walk], seed=5)
    assert (env.obs_dim, env.act_dim) == (OBS_DIM, ACTION_DIM)
    obs = env.reset()
    assert obs.shape == (OBS_DIM,) and obs.dtype == np.float32
    _, _, _, _, info = env.step(np.zeros(ACTION_DIM))
    pd = TrackingEnv([walk])
    pd.reset(0, START)
    *_, pd_info = pd.step(np.zeros(69))
    assert set(pd_info) <= set(info) and info["qp_fallback"] in (0.0, 1.0)
    for k, v in pd_info.items():
        assert np.shape(info[k]) == np.shape(v), k
    assert amp_features({k: np.asarray(v)[None] for k, v in info.items()}).shape[0] == 1
    # one humanoid per subject, one controller and plan per reference
    env.reset(0, 0)
    env.reset(1, 0)
    assert len(env._envs) == 1 and len(env._controllers) == 2
    # a fall ends the episode (pelvis lower than the configured height)
    fall = WbcTrackingEnv([walk], config=TrackingConfig(min_root_height=2.0))
    fall.reset(0, START)
    assert fall.step(np.zeros(ACTION_DIM))[2]
    with pytest.raises(ValueError, match="leaves no step"):
        fall.reset(0, walk.num_frames - 1)
