"""The balance feedforward (services/dynamics/balance.py) and the dynamically consistent CoM
path of procedural motion (services/motion/com_dynamics.py)."""

from __future__ import annotations

import numpy as np
import pytest

from services.body import humanoid as hum
from services.body.anthropometry import body_com
from services.body.skeleton import Skeleton
from services.dynamics.env import BaseControl, HumanoidEnv
from services.dynamics.reference import standing_reference
from services.motion.activities import Stand, Walk
from services.motion.com_dynamics import lipm_com, zmp
from services.motion.gait_params import GaitParams, Subject
from services.motion.procedural import generate
from services.motion.soles import sole_world


def _stand_after_push(push_mps: float, balance: bool, seconds: float = 4.0) -> float:
    """Seconds a standing humanoid stays up (pelvis above 0.5 m) after a forward push."""
    ref = standing_reference(seconds=seconds, fps=60.0)
    env = HumanoidEnv(ref.height_m, ref.mass_kg)
    qpos, qvel, _ = ref.init_state(0)
    qvel = qvel.copy()
    qvel[0] = push_mps
    env.reset(None, qpos=qpos, qvel=qvel)
    control = BaseControl(balance=balance, velocity_lead=False)
    for t in range(1, ref.num_frames):
        state = env.step(env.base_targets(ref, t, control)).state
        if state.root_height < 0.5:
            return t / ref.fps
    return seconds


def test_balance_feedforward_holds_a_push_that_topples_plain_pd() -> None:
    assert _stand_after_push(0.3, balance=False) < 3.0
    assert _stand_after_push(0.3, balance=True) == pytest.approx(4.0)


def test_balance_feedforward_is_pd_target_offsets_only() -> None:
    ref = standing_reference(seconds=1.0, fps=60.0)
    env = HumanoidEnv(ref.height_m, ref.mass_kg)
    env.reset(ref, 0)
    off = env.balance.offsets(ref, 1, np.ones(2))
    assert off.shape == (hum.NU,) and np.isfinite(off).all()
    assert np.abs(off).max() <= env.balance.gains.max_offset
    assert np.abs(off).max() > 1e-3  # it does carry the weight
    for _ in range(30):
        env.step(env.base_targets(ref, 1, BaseControl(balance=True, velocity_lead=False)))
        assert not env.data.xfrc_applied.any() and not env.data.qfrc_applied.any()


def test_a_foot_the_insole_reports_lifted_carries_no_weight() -> None:
    ref = standing_reference(seconds=1.0, fps=60.0)
    env = HumanoidEnv(ref.height_m, ref.mass_kg)
    env.reset(ref, 0)
    both = env.balance.torques(ref, 1, np.ones(2))
    left_only = env.balance.torques(ref, 1, np.array([1.0, 0.0]))  # right off the floor in sim
    assert np.abs(left_only - both).max() > 1.0  # N·m: the load moved
    ref.insole_contact = np.array(ref.insole_contact)
    ref.insole_contact[1, 1] = 0.0  # the right insole reads no load at frame 1
    # touching in the simulation but lifted by the person: as if it were off the floor
    np.testing.assert_array_equal(env.balance.torques(ref, 1, np.ones(2)), left_only)
    nobody = env.balance.torques(ref, 1, np.array([0.0, 1.0]))  # left off the floor in sim
    assert np.allclose(nobody, env.balance.torques(ref, 1, np.zeros(2)))  # gravity comp only
    ref.insole_contact = ref.insole_grf = ref.insole_cop = None  # no insoles
    # the simulation decides, with equal shares (the standing insoles load both feet alike)
    np.testing.assert_allclose(env.balance.torques(ref, 1, np.ones(2)), both, atol=1.0)
    assert np.abs(env.balance.torques(ref, 1, np.ones(2)) - left_only).max() > 1.0


def test_lipm_path_has_its_zmp_on_the_given_centre_of_pressure() -> None:
    fps, n = 60.0, 240
    t = np.arange(n) / fps
    cop = np.stack([0.1 * np.sign(np.sin(2 * np.pi * t)), np.zeros(n)], axis=-1)
    com = np.zeros((n, 3))
    com[:, 2] = 0.9
    x = lipm_com(cop, np.ones(n, bool), com, fps)
    # the discrete pendulum: x'' (second difference) = g / z · (x − cop)
    acc = (x[2:] - 2 * x[1:-1] + x[:-2]) * fps * fps
    assert np.abs(x[1:-1] - 0.9 / 9.81 * acc - cop[1:-1]).max() < 1e-9
    z = zmp(np.concatenate([x, com[:, 2:]], axis=-1), fps)  # smoother stencil: close
    assert np.median(np.abs(z - cop)) < 0.01
    assert np.abs(x).max() < 0.1  # the bounded solution stays between the supports


def test_procedural_walking_keeps_its_zmp_near_the_stance_foot() -> None:
    subject = Subject(1.75, 72.0)
    m = generate([Stand(duration=1.0), Walk(steps=10, gait=GaitParams(speed=1.3)),
                  Stand(duration=1.0)], subject)
    skel = Skeleton(subject.height_m)
    pos, glob = m.global_pose()
    com = body_com(skel, subject.mass_kg, pos, glob)
    z = zmp(com, m.fps)
    soles = sole_world(m.skeleton, pos, glob)  # (T, 2, 3, 3)
    single = m.contact.sum(-1) == 1
    dist = []
    for f in np.flatnonzero(single)[3:-3]:
        side = int(np.argmax(m.contact[f]))
        pts = soles[f, side, :, :2]
        dist.append(np.linalg.norm(pts - z[f], axis=-1).min())
    # within ~the foot's extent of a sole point in single support (before: up to 0.4 m)
    assert np.percentile(dist, 90) < 0.08
