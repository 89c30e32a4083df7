"""Rollout with fall recovery: result layout, a forced fall triggers recovery, the output
stays continuous, and no external force is ever applied."""

from __future__ import annotations

import numpy as np
import pytest

from services.dynamics.amp import Discriminator
from services.dynamics.env import OBS_DIM, BaseControl, HumanoidEnv
from services.dynamics.policy import ActorCritic
from services.dynamics.reference import Reference
from services.dynamics.rollout import DynamicsNet, RecoveryConfig, rollout
from services.motion.procedural import generate_motion
from services.result import FRAME_FIELDS, Result


@pytest.fixture(scope="module")
def ref() -> Reference:
    return Reference.from_motion(generate_motion(11, 3.0), name="walk")


@pytest.fixture(scope="module")
def net() -> DynamicsNet:
    import torch

    torch.manual_seed(0)
    return DynamicsNet(ActorCritic(OBS_DIM, 69, hidden=(32,)), Discriminator(hidden=(16,)),
                       zero_residual=True)


def test_result_layout_and_no_external_force(ref, net):
    env = HumanoidEnv(ref.height_m, ref.mass_kg)
    out = rollout(ref, net, env=env)
    T = ref.num_frames
    shapes = {"root_pos": (T, 3), "joint_quat": (T, 24, 4), "joint_pos": (T, 24, 3),
              "torque": (T, 23, 3), "grf": (T, 2, 3), "contact": (T, 2), "source": (T,)}
    assert Result.from_arrays(out).num_frames == T  # the RESULT contract holds
    for k in FRAME_FIELDS:
        assert out[k].shape == shapes[k] and np.isfinite(out[k]).all(), k
    assert float(out["fps"]) == 60.0
    assert not env.data.xfrc_applied.any() and not env.data.qfrc_applied.any()
    assert np.abs(np.linalg.norm(out["joint_quat"], axis=-1) - 1).max() < 1e-4
    # the humanoid carries its weight through the feet while simulated
    sim = out["source"] == 0
    mg = ref.mass_kg * 9.81
    assert 0.5 * mg < out["grf"][sim, :, 2].sum(-1).mean() < 1.5 * mg


def test_forced_fall_triggers_recovery_and_output_is_continuous(ref, net):
    out = rollout(ref, net, RecoveryConfig(), force_fall_at=90)
    src = out["source"]
    assert src[90] == 1 and src[31:91].all()  # the last second before the fall is recovered
    assert src[:31].sum() == 0
    # the reset stands the humanoid on the floor: simulation resumes at once, on a foot
    assert src[91] == 0 and out["contact"][91].any()
    step = np.linalg.norm(np.diff(out["root_pos"], axis=0), axis=-1)
    assert step.max() < 0.08  # no jump: < 4.8 m/s between frames
    # after recovery the pelvis is back at walking height, not on the floor
    assert out["root_pos"][91:100, 2].min() > 0.6


def test_numpy_inference_equals_the_torch_policy() -> None:
    import torch

    from services.dynamics.env import OBS_DIM
    from services.dynamics.policy import ActorCritic
    from services.dynamics.rollout import _NumpyActor
    from services.dynamics.terrain import MAP_DIM

    torch.manual_seed(0)
    policy = ActorCritic(OBS_DIM, 69, (64, 32), map_dim=MAP_DIM)
    with torch.no_grad():  # a trained-looking policy: non-trivial weights and normalisation
        for p in policy.actor.parameters():
            p.normal_(0.0, 0.2)
        policy.norm.update(torch.randn(500, OBS_DIM) * 3.0 + 1.0)
    obs = (np.random.default_rng(0).normal(size=(5, OBS_DIM)) * 3.0).astype(np.float32)
    want = policy.mean_residual(torch.from_numpy(obs)).numpy()
    got = np.stack([_NumpyActor(policy)(o) for o in obs])
    np.testing.assert_allclose(got, want, atol=1e-5)
    assert np.abs(want).max() > 0.05  # the comparison is not between zeros


@pytest.mark.parametrize(("controller", "balance", "trained", "pd_only"), [
    ({"balance": True, "velocity_lead": True}, None, (True, True), (False, False)),
    ({"balance": True}, None, (True, False), (False, False)),  # saved before velocity_lead
    ({}, None, (False, False), (False, False)),  # saved before both
    ({"balance": False, "velocity_lead": True}, True, (True, True), (True, False)),
])
def test_load_takes_the_base_control_as_trained(tmp_path, controller, balance, trained,
                                                pd_only) -> None:
    import torch

    policy, disc = ActorCritic(OBS_DIM, 69, hidden=(8,)), Discriminator(hidden=(8,))
    ck = {"kind": "dynamics", "policy_config": policy.config, "policy": policy.state_dict(),
          "disc_config": disc.config, "disc": disc.state_dict()}
    if controller:
        ck["controller"] = controller
    path = tmp_path / "d.pt"
    torch.save(ck, path)
    assert DynamicsNet.load(path, balance=balance).control == BaseControl(*trained)
    assert DynamicsNet.load(path, zero_residual=True, balance=balance).control == \
        BaseControl(*pd_only)
    assert BaseControl.from_dict(BaseControl(*trained).as_dict()) == BaseControl(*trained)


_ESTIMATE_FIELDS = ("fps", "height_m", "mass_kg", "joint_rel", "global_quat", "local_quat",
                    "key_vel", "sensors")


def _without_insoles(ref: Reference) -> Reference:
    return Reference(**{k: getattr(ref, k) for k in (*_ESTIMATE_FIELDS, "truth", "name")},
                     insole_grf=None, insole_cop=None, insole_contact=None)


def test_a_reference_without_insoles_never_reads_them(ref, net):
    bare = _without_insoles(ref)
    assert not bare.has_insoles and ref.has_insoles
    # the full base (balance feedforward, velocity lead) around a zero residual
    balanced = DynamicsNet(net.policy, net.disc, zero_residual=True, control=BaseControl())
    out = rollout(bare, balanced, force_fall_at=90)
    rec = out["source"] == 1
    assert rec.any() and np.isfinite(out["grf"]).all()
    # recovered frames: the feet the estimate holds still carry the body weight between them
    c = out["contact"][rec]
    total = out["grf"][rec, :, 2].sum(axis=1)
    mg = ref.mass_kg * 9.81
    assert np.allclose(total[c.sum(1) > 0], mg, rtol=1e-4)
    assert np.all(out["grf"][rec, :, 2][c == 0] == 0.0)
    with pytest.raises(ValueError, match="together"):
        Reference(**{k: getattr(bare, k) for k in _ESTIMATE_FIELDS},
                  insole_grf=ref.insole_grf, insole_cop=None, insole_contact=None)


def test_recovered_frames_stand_on_the_floor(ref, net):
    from services.body import rotations as rot
    from services.body.skeleton import Skeleton
    from services.dynamics.rollout import _floor_offsets
    from services.motion.soles import sole_world

    heights = np.broadcast_to(np.array([0.03, -0.02, 0.10, 0.05])[:, None, None], (4, 2, 3))
    contact = np.array([[1, 0], [0, 0], [0, 1], [0, 0]], float)
    np.testing.assert_allclose(_floor_offsets(heights, contact), [-0.03, -0.065, -0.10, -0.10])
    assert not _floor_offsets(heights, np.zeros((4, 2))).any()
    out = rollout(ref, net, force_fall_at=90)
    rec = (out["source"] == 1) & (out["contact"].max(axis=1) > 0.5)
    assert rec.sum() > 30
    skel = Skeleton(ref.height_m)
    glob = skel.fk(rot.quat_normalize(out["joint_quat"][rec].astype(float)),
                   out["root_pos"][rec].astype(float))[1]
    low = sole_world(skel, out["joint_pos"][rec].astype(float), glob)[..., 2].min(axis=(1, 2))
    assert np.abs(low).max() < 1e-3
