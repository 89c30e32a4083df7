"""The velocity lead of DynamicsNet's base targets (HumanoidEnv.base_targets with
BaseControl.velocity_lead): causal target rates, the offset (kd / kp) · θ̇*, and what it is
for — without it the actuators' damping brakes a walking humanoid behind its reference."""

from __future__ import annotations

import numpy as np
import pytest

from services.dynamics.env import BaseControl, HumanoidEnv
from services.dynamics.reference import Reference
from services.motion.activities import Stand, Walk
from services.motion.gait_params import GaitParams, Subject
from services.motion.procedural import generate


@pytest.fixture(scope="module")
def walk() -> Reference:
    """An oracle reference (estimate = truth) of 8 s of walking at 1.3 m/s."""
    m = generate([Stand(duration=0.5), Walk(steps=12, gait=GaitParams(speed=1.3))],
                 Subject(1.75, 72.0))
    return Reference.from_motion(m, name="walk")


def test_target_rates_are_causal_two_frame_differences(walk: Reference) -> None:
    th = np.unwrap(walk.targets, axis=0)
    rates = walk.target_rates
    t = 200
    np.testing.assert_allclose(rates[t], (th[t] - th[t - 2]) * walk.fps / 2, atol=1e-12)
    np.testing.assert_allclose(rates[1], (th[1] - th[0]) * walk.fps, atol=1e-12)
    assert not rates[0].any()
    # frame t depends on the estimate up to t only
    cut = Reference.from_motion(_truncated(walk, t + 1))
    np.testing.assert_allclose(cut.target_rates[: t + 1], rates[: t + 1], atol=1e-12)


def _truncated(ref: Reference, n: int):
    from services.motion.clip import Motion

    return Motion(fps=ref.fps, root_pos=ref.truth.root_pos[:n], local_quat=ref.local_quat[:n],
                  height_m=ref.height_m, mass_kg=ref.mass_kg, contact=ref.truth.contact[:n],
                  labels=["cut"])


def test_lead_offsets_are_kd_over_kp_times_the_target_rate(walk: Reference) -> None:
    env = HumanoidEnv(walk.height_m, walk.mass_kg)
    env.reset(walk, 100)
    lead = env.base_targets(walk, 101, BaseControl(balance=False, velocity_lead=True))
    plain = env.base_targets(walk, 101, BaseControl(balance=False, velocity_lead=False))
    np.testing.assert_allclose(lead - plain, env.spec.kd / env.spec.kp * walk.target_rates[101],
                               atol=1e-12)
    np.testing.assert_array_equal(plain, walk.targets[101])


def _forward_lag(walk: Reference, lead: bool, starts: np.ndarray, frames: int = 10) -> float:
    """Mean forward speed of the simulated pelvis minus the reference's, `frames` steps after
    reference-state init at each start (m/s; negative: the humanoid falls behind)."""
    env = HumanoidEnv(walk.height_m, walk.mass_kg)
    control = BaseControl(balance=True, velocity_lead=lead)
    qvel = walk.truth_qvel
    out = []
    for s in starts:
        env.reset(walk, int(s))
        for k in range(1, frames + 1):
            state = env.step(env.base_targets(walk, int(s) + k, control)).state
        v = qvel[int(s) + frames, :2]
        out.append(float((state.root_lin_vel[:2] - v) @ (v / np.linalg.norm(v))))
    return float(np.mean(out))


def test_without_the_lead_the_damping_brakes_the_walk(walk: Reference) -> None:
    speed = np.linalg.norm(walk.truth_qvel[:, :2], axis=1)
    starts = np.flatnonzero(speed > 1.0)[40:-80:25][:12]
    braked = _forward_lag(walk, lead=False, starts=starts)
    led = _forward_lag(walk, lead=True, starts=starts)
    assert braked < -0.1
    assert abs(led) < 0.5 * abs(braked)
