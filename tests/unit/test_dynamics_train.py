"""DynamicsNet training: a tiny PPO + AMP run writes weights, a CSV log and a checkpoint it
resumes from; the result loads as a DynamicsNet."""

from __future__ import annotations

import csv
from pathlib import Path

import pytest
import torch

from services.dynamics.env import BaseControl
from services.dynamics.rollout import DynamicsNet
from services.dynamics.train import DynamicsTrainConfig, train
from services.kinematics.model import KinematicsNet
from services.kinematics.train import TrainConfig, save_weights


@pytest.fixture
def tiny_kinematics(tmp_path) -> Path:
    path = tmp_path / "k.pt"
    save_weights(KinematicsNet(hidden=16, layers=1), TrainConfig(), path, {})
    return path


def test_tiny_training_run_resumes(synth_dir, tiny_kinematics, tmp_path):
    out = tmp_path / "dyn.pt"
    cfg = DynamicsTrainConfig(sequences=2, envs=2, workers=0, horizon=8, max_iterations=2,
                              hidden=(32,), disc_batch=16)
    s1 = train(synth_dir, out, cfg, tiny_kinematics, progress=False, manifest_name=None)
    assert s1["iterations"] == 2 and s1["samples"] == 2 * 2 * 8
    with out.with_suffix(".log.csv").open() as f:
        rows = list(csv.DictReader(f))
    assert [int(r["iteration"]) for r in rows] == [1, 2]
    assert all(float(r["samples_per_s"]) > 0 for r in rows)
    assert 0.0 <= float(rows[-1]["disc_acc"]) <= 1.0
    # resuming with a larger budget continues from the checkpoint
    cfg2 = DynamicsTrainConfig(**{**cfg.__dict__, "max_iterations": 3})
    s2 = train(synth_dir, out, cfg2, tiny_kinematics, progress=False, manifest_name=None)
    assert s2["iterations"] == 3 and s2["samples"] == 3 * 2 * 8
    with out.with_suffix(".log.csv").open() as f:
        assert [int(r["iteration"]) for r in csv.DictReader(f)] == [1, 2, 3]
    net = DynamicsNet.load(out)
    assert net.policy.config["hidden"] == [32]
    assert net.control == cfg.control == BaseControl(balance=True, velocity_lead=True)
    # checkpoints keep the base control's settings as flat keys (as the shipped one has them)
    saved = torch.load(out.with_suffix(".ckpt"), weights_only=False)["config"]
    assert saved == cfg2.as_dict() and "control" not in saved
    assert (saved["balance"], saved["velocity_lead"]) == (True, True)
    # changing what is learned is refused
    with pytest.raises(ValueError, match="other settings"):
        train(synth_dir, out, DynamicsTrainConfig(**{**cfg.__dict__, "lr": 1.0}),
              tiny_kinematics, progress=False, manifest_name=None)


def test_warm_start_begins_from_the_source_policy(synth_dir, tiny_kinematics, tmp_path):
    cfg = DynamicsTrainConfig(sequences=2, envs=2, workers=0, horizon=8, max_iterations=1,
                              hidden=(32,), disc_batch=16)
    src = tmp_path / "src.pt"
    train(synth_dir, src, cfg, tiny_kinematics, progress=False, manifest_name=None)
    # no time budget: the output is the warm start itself, and it records its source
    warm = tmp_path / "warm.pt"
    s = train(synth_dir, warm, DynamicsTrainConfig(**{**cfg.__dict__, "init_from": str(src),
                                                      "minutes": 0.0}),
              tiny_kinematics, progress=False, manifest_name=None)
    a, b = DynamicsNet.load(src), DynamicsNet.load(warm)
    for (name, x), y in zip(a.policy.state_dict().items(), b.policy.state_dict().values(),
                            strict=True):
        assert (x == y).all(), name
    assert s["iterations"] == 0
    assert s["warm_start"]["iterations"] == 1 and len(s["warm_start"]["sha256"]) == 64
    assert s["total_training_min"] >= s["warm_start"]["total_training_min"]
    with pytest.raises(ValueError, match="other network shapes"):
        train(synth_dir, tmp_path / "bad.pt",
              DynamicsTrainConfig(**{**cfg.__dict__, "init_from": str(src), "hidden": (16,)}),
              tiny_kinematics, progress=False, manifest_name=None)


def test_qp_base_training_runs_resumes_and_loads(synth_dir, tiny_kinematics, tmp_path):
    from typer.testing import CliRunner

    from services.cli import app
    from services.dynamics.wbc_config import ACTION_DIM
    from services.dynamics.wbc_env import QP_BOUNDS

    out = tmp_path / "dyn_qp.pt"
    args = ["train", "dynamics", "--data", str(synth_dir), "--out", str(out), "--base", "qp",
            "--sequences", "2", "--envs", "2", "--workers", "0", "--horizon", "8",
            "--kinematics", str(tiny_kinematics)]
    runner = CliRunner()
    r = runner.invoke(app, [*args, "--max-iterations", "2"])
    assert r.exit_code == 0, r.output
    r = runner.invoke(app, [*args, "--max-iterations", "3"])  # resumes from the checkpoint
    assert r.exit_code == 0, r.output
    with out.with_suffix(".log.csv").open() as f:
        rows = list(csv.DictReader(f))
    assert [int(r["iteration"]) for r in rows] == [1, 2, 3]
    assert all(0.0 <= float(r["qp_fallbacks_per_1000"]) <= 1000.0 for r in rows)
    ck = torch.load(out, weights_only=False)
    assert ck["controller"] == {"balance": False, "velocity_lead": False, "wbc": True}
    assert ck["train"]["iterations"] == 3 and ck["train"]["samples"] == 3 * 2 * 8
    assert ck["residual_bounds"] == QP_BOUNDS.as_dict()
    net = DynamicsNet.load(out)
    assert net.control.wbc and not net.zero_residual
    assert net.policy.config["act_dim"] == ACTION_DIM
    assert runner.invoke(app, [*args[:-2], "--base", "pid"]).exit_code == 2


def test_the_untrained_qp_policy_is_exactly_the_base(synth_dir, tiny_kinematics, tmp_path):
    import numpy as np

    from services.dynamics.env import OBS_DIM

    out = tmp_path / "untrained.pt"
    cfg = DynamicsTrainConfig.qp_base(sequences=2, envs=2, workers=0, horizon=8, minutes=0.0,
                                      hidden=(32,), disc_batch=16)
    assert train(synth_dir, out, cfg, tiny_kinematics, progress=False,
                 manifest_name=None)["iterations"] == 0
    net = DynamicsNet.load(out)
    obs = np.random.default_rng(0).normal(size=(8, OBS_DIM)).astype(np.float32) * 3.0
    for o in obs:
        r = net.qp_residual(o)
        assert not (r.root.any() or r.landing.any() or r.posture.any())
    dist, _ = net.policy.distribution(torch.as_tensor(obs))
    assert not dist.mean.any()
    # zero mean, not zero gradient: one policy-gradient step moves it
    loss = -(dist.log_prob(torch.full(dist.mean.shape, 0.1)).sum(-1) * torch.arange(8.0)).mean()
    loss.backward()
    assert net.policy.actor[-1].weight.grad.abs().max() > 0
    with pytest.raises(ValueError, match="max_residual=0.5"):
        DynamicsTrainConfig.qp_base(max_residual=0.5)


def test_the_qp_lineage_records_its_base_version_and_needs_anchored_rewards():
    from services.dynamics.train import DynamicsTrainConfig
    from services.dynamics.wbc_config import QP_BASE_VERSION
    from services.weights.checkpoint import check_resumable

    cfg = DynamicsTrainConfig.qp_base()
    assert cfg.as_dict()["qp_base_version"] == QP_BASE_VERSION
    older = {**cfg.as_dict(), "qp_base_version": QP_BASE_VERSION - 1}
    with pytest.raises(ValueError, match="qp_base_version"):
        check_resumable(older, cfg.as_dict(), (), Path("x.ckpt"))
    with pytest.raises(ValueError, match="anchor_xy"):
        DynamicsTrainConfig.qp_base(anchor_xy=False)
    assert DynamicsTrainConfig().qp_base_version == 0
