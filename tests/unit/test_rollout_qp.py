"""Inference with a DynamicsNet trained on the whole-body QP base: the checkpoint loads, the
policy's residual reaches the controller every step, within its bounds, and changes the
result; a zero-mean policy is the zero-residual base exactly."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import torch

from services.dynamics.amp import Discriminator
from services.dynamics.env import OBS_DIM, BaseControl
from services.dynamics.policy import ActorCritic
from services.dynamics.reference import Reference
from services.dynamics.rollout import DynamicsNet, rollout
from services.dynamics.wbc import WholeBodyController
from services.dynamics.wbc_config import ACTION_DIM, QP_BASE_VERSION, WbcResidual
from services.dynamics.wbc_env import QP_BOUNDS
from services.motion.procedural import generate_motion

QP = BaseControl(balance=False, velocity_lead=False, wbc=True)


@pytest.fixture(scope="module")
def ref() -> Reference:
    return Reference.from_motion(generate_motion(11, 1.5), name="walk")


def _save(path: Path, zero_mean: bool, bounds: bool = True, act_dim: int = ACTION_DIM,
          version: int = QP_BASE_VERSION) -> Path:
    torch.manual_seed(3)
    policy = ActorCritic(OBS_DIM, act_dim, hidden=(16,), max_residual=1.0)
    with torch.no_grad():
        if zero_mean:
            policy.zero_mean()
        else:  # a random policy whose residuals are far from zero
            for p in policy.actor.parameters():
                p.normal_(0.0, 0.3)
    disc = Discriminator(hidden=(8,))
    ck = {"kind": "dynamics", "policy_config": policy.config, "policy": policy.state_dict(),
          "disc_config": disc.config, "disc": disc.state_dict(), "controller": QP.as_dict(),
          "train": {"config": {"qp_base_version": version}}}
    if bounds:
        ck["residual_bounds"] = QP_BOUNDS.as_dict()
    torch.save(ck, path)
    return path


def _record_residuals(monkeypatch) -> list[WbcResidual]:
    seen: list[WbcResidual] = []
    command = WholeBodyController.command

    def spy(self, plan, t, residual):
        seen.append(residual)
        return command(self, plan, t, residual)

    monkeypatch.setattr(WholeBodyController, "command", spy)
    return seen


def test_a_qp_policy_checkpoint_drives_the_controller(ref, tmp_path, monkeypatch):
    path = _save(tmp_path / "qp.pt", zero_mean=False)
    net = DynamicsNet.load(path)
    assert net.control == QP and not net.zero_residual and net.qp_bounds == QP_BOUNDS
    seen = _record_residuals(monkeypatch)
    out = rollout(ref, net)
    assert len(seen) == ref.num_frames - 1  # one QP per step, each with the policy's residual
    posture = np.stack([r.posture for r in seen])
    assert np.abs(posture).max() == pytest.approx(QP_BOUNDS.posture)  # saturated, in bounds
    assert np.abs(np.stack([r.root for r in seen])).max() <= QP_BOUNDS.root
    assert np.isfinite(out["joint_pos"]).all()
    seen.clear()
    base = rollout(ref, DynamicsNet.load(path, zero_residual=True))
    assert all(not r.posture.any() and not r.root.any() for r in seen)
    sim = (out["source"] == 0) & (base["source"] == 0)
    assert np.abs(out["joint_pos"][sim] - base["joint_pos"][sim]).max() > 0.02


def test_a_zero_mean_qp_policy_is_the_base_exactly(ref, tmp_path):
    path = _save(tmp_path / "zero.pt", zero_mean=True)
    out = rollout(ref, DynamicsNet.load(path))
    base = rollout(ref, DynamicsNet.load(path, zero_residual=True))
    for k in ("root_pos", "joint_pos", "torque", "grf", "source"):
        assert np.array_equal(out[k], base[k]), k


def test_qp_checkpoints_that_cannot_drive_the_qp_are_refused(tmp_path):
    with pytest.raises(ValueError, match="without its residual_bounds"):
        DynamicsNet.load(_save(tmp_path / "a.pt", zero_mean=True, bounds=False))
    with pytest.raises(ValueError, match="no policy for the QP base"):
        DynamicsNet.load(_save(tmp_path / "b.pt", zero_mean=True, act_dim=69))
    # a residual learned around another version of the base
    old = _save(tmp_path / "old.pt", zero_mean=True, version=QP_BASE_VERSION - 1)
    with pytest.raises(ValueError, match=f"trained on QP base version {QP_BASE_VERSION - 1}"):
        DynamicsNet.load(old)
    assert DynamicsNet.load(old, zero_residual=True).zero_residual
    # a PD-base policy has no QP residual: only its zero-residual base runs on the QP
    policy, disc = ActorCritic(OBS_DIM, 69, hidden=(8,)), Discriminator(hidden=(8,))
    pd = tmp_path / "pd.pt"
    torch.save({"kind": "dynamics", "policy_config": policy.config,
                "policy": policy.state_dict(), "disc_config": disc.config,
                "disc": disc.state_dict(), "controller": BaseControl().as_dict()}, pd)
    with pytest.raises(ValueError, match="no policy for the QP base"):
        DynamicsNet.load(pd, wbc=True)
    assert DynamicsNet.load(pd, zero_residual=True, wbc=True).control.wbc


def test_the_pipeline_ships_the_trained_residual_policy_on_the_qp_base():
    from services.dynamics.rollout import shipped_dynamics

    net = shipped_dynamics("qp")
    assert net.name == "dynamics_qp.pt" and net.control.wbc and not net.zero_residual
    assert shipped_dynamics("policy").name == "dynamics.pt"
    with pytest.raises(ValueError, match="'pd' is not 'qp' or 'policy'"):
        shipped_dynamics("pd")
