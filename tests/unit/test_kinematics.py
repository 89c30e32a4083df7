"""KinematicsNet: shapes, streaming equals whole-sequence, a smoke training lowers the loss,
and the shipped weights load."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from services.kinematics.features import (
    FA_DIM,
    FP_DIM,
    KV_DIM,
    LP_DIM,
    NUM_INPUTS,
    decode,
    session_features,
)
from services.kinematics.model import KinematicsNet, stack_outputs
from services.kinematics.streaming import KinematicsStream


def test_output_shapes():
    model = KinematicsNet(hidden=32).eval()
    out = model(torch.randn(3, 50, NUM_INPUTS))
    assert out["lp"].shape == (3, 50, LP_DIM) == (3, 50, 15)
    assert out["fp"].shape == (3, 50, FP_DIM) == (3, 50, 69)
    assert out["fa"].shape == (3, 50, FA_DIM) == (3, 50, 144)
    assert out["kv"].shape == (3, 50, KV_DIM) == (3, 50, 18)


def test_streaming_equals_whole_sequence():
    torch.manual_seed(0)
    model = KinematicsNet(hidden=48).eval()
    x = torch.randn(1, 240, NUM_INPUTS)
    with torch.no_grad():
        whole = stack_outputs(model(x))[0].numpy()
    stream = KinematicsStream(model)
    live = np.stack([stream.step(x[0, t].numpy()) for t in range(240)])
    assert np.abs(live - whole).max() < 1e-5
    stream.reset()  # a new sequence starts from its own first frame
    again = np.stack([stream.step(x[0, t].numpy()) for t in range(10)])
    assert np.abs(again - whole[:10]).max() < 1e-5


def test_features_and_decode_are_heading_invariant(synth_dir):
    """Rotating the whole session about z changes neither the features nor the local pose."""
    from services.body import rotations as rot
    from services.sensors.format import read_session

    s = read_session(sorted(synth_dir.glob("*.npz"))[0])
    x = session_features(s)
    q = rot.quat_about_z(np.array(1.1))
    s2 = read_session(sorted(synth_dir.glob("*.npz"))[0])
    s2.imu_ori = rot.quat_mul(np.broadcast_to(q, s2.imu_ori.shape), s2.imu_ori)
    s2.imu_acc = rot.quat_apply(np.broadcast_to(q, (*s2.imu_acc.shape[:-1], 4)), s2.imu_acc)
    assert np.abs(session_features(s2) - x).max() < 1e-5
    out = np.random.default_rng(0).normal(size=(x.shape[0], 246)).astype(np.float32)
    a = decode(out, s.imu_ori, 1.7, 60.0)
    b = decode(out, s2.imu_ori, 1.7, 60.0)
    assert np.abs(rot.quat_geodesic(a.local_quat[:, 1:], b.local_quat[:, 1:])).max() < 1e-5


def test_smoke_training_lowers_loss(synth_dir, tmp_path):
    from services.kinematics.train import TrainConfig, train

    cfg = TrainConfig(hidden=32, layers=1, batch=8, window=60, finetune_window=60,
                      pretrain_epochs=2, finetune_epochs=1, threads=1, minutes=5,
                      val_fraction=0.25, epoch_frames=8 * 60 * 6)
    out = tmp_path / "k.pt"
    summary = train(synth_dir, out, cfg, progress=False, manifest_name=None)
    hist = summary["history"]
    assert out.exists() and len(hist) == 3
    assert hist[1]["loss"] < hist[0]["loss"] or hist[-1]["loss"] < hist[0]["loss"]
    assert hist[-1]["train_loss"] < hist[0]["train_loss"]


def test_shipped_weights_load_and_run(synth_dir):
    from services.kinematics.infer import estimate, load_model
    from services.sensors.format import read_session
    from services.settings import get_settings

    path = get_settings().weights_dir / "kinematics.pt"
    if not path.exists():
        pytest.fail(f"shipped weights missing: {path}")
    model = load_model(path)
    s = read_session(sorted(synth_dir.glob("*.npz"))[0])
    est = estimate(s, model)
    T = s.num_frames
    assert est.joint_rel.shape == (T, 24, 3) and est.local_quat.shape == (T, 24, 4)
    assert np.isfinite(est.key_vel).all()
    # a trained net is far better than chance on the relative joint positions
    err = np.linalg.norm(est.joint_rel - (s.truth["truth_joint_pos"]
                                          - s.truth["truth_joint_pos"][:, :1]), axis=-1)
    assert err.mean() < 0.1
