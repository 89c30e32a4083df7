"""Foot-IMU odometry (services.sensors.odometry) and its fusion into the kinematic estimate
(services.kinematics.fusion): stride lengths against the truth of a synthetic walk, walking
speed restored from a wrongly scaled network velocity, no change without reliable strides, and
clear errors for bad input."""

from __future__ import annotations

from dataclasses import replace
from functools import cache

import numpy as np
import pytest

from services.body.skeleton import FOOT_JOINTS, KEY_JOINTS, LEAF_JOINTS, Skeleton
from services.kinematics.features import KinematicEstimate, velocities
from services.kinematics.fusion import fuse_odometry, network_share, velocity_correction
from services.motion.activities import Stand, Walk
from services.motion.gait_params import GaitParams, Subject
from services.motion.procedural import generate
from services.sensors.format import SESSION_ARRAYS, Session
from services.sensors.noise import NoiseModel
from services.sensors.odometry import (
    foot_odometry,
    positions,
    session_odometry,
    still_frames,
    zupt_velocity,
)
from services.sensors.synth import motion_to_session
from services.signals import contact_runs

FPS = 60.0
SUBJECT = Subject(1.75, 72.0)
SPEED, STRIDE = 1.2, 1.4
HEADING = 0.7  # rad: the walk is not along a world axis


@cache
def _walk() -> Session:
    m = generate([Stand(0.8), Walk(12, GaitParams(speed=SPEED, stride_length=STRIDE))],
                 SUBJECT, heading=HEADING)
    return motion_to_session(m, NoiseModel(), np.random.default_rng(0))


@cache
def _standing() -> Session:
    m = generate([Stand(4.0, weight_shift=True, shift_period=2.0)], SUBJECT)
    return motion_to_session(m, NoiseModel(), np.random.default_rng(1))


def _copy(s: Session, **arrays: np.ndarray) -> Session:
    return replace(s, **arrays, meta=s.meta.model_copy(deep=True), truth=dict(s.truth))


def _truth_estimate(s: Session, vel_scale: float = 1.0) -> KinematicEstimate:
    """A KinematicEstimate equal to the session's truth, velocities scaled by vel_scale."""
    skel = Skeleton(s.meta.subject.height_m)
    local = s.truth["truth_joint_quat"]
    pos, glob = skel.fk(local, s.truth["truth_root_pos"])
    rel = pos - pos[:, :1]
    return KinematicEstimate(leaf_rel=rel[:, list(LEAF_JOINTS)], joint_rel=rel,
                             global_quat=glob, local_quat=local,
                             key_vel=vel_scale * velocities(pos[:, list(KEY_JOINTS)], FPS),
                             fps=FPS)


def _steady(s: Session) -> tuple[int, int]:
    """Frames between the third and the third-last heel strike of the walk."""
    strikes = sorted(a for side in (0, 1) for a, _ in contact_runs(s.insole_contact[:, side])
                     if a > 0)
    return strikes[3], strikes[-3]


# ---------------------------------------------------------------- odometry


def test_stride_lengths_match_the_truth_of_a_synthetic_walk():
    s = _walk()
    ankles = s.truth["truth_joint_pos"][:, list(FOOT_JOINTS), :2]
    for side, foot in enumerate(session_odometry(s)):
        assert foot is not None
        strides = foot.reliable_strides
        assert len(strides) == len(foot.strides) >= 5
        for st in strides:
            truth = float(np.linalg.norm(ankles[st.end, side] - ankles[st.start, side]))
            assert st.length_m == pytest.approx(truth, rel=0.02, abs=0.01)
        steady = [st.length_m for st in strides if st.length_m > 0.9 * STRIDE]
        assert len(steady) >= 3
        assert np.median(steady) == pytest.approx(STRIDE, rel=0.03)
        # the path heads where the subject walks
        d = np.sum([st.displacement for st in strides], axis=0)
        assert np.arctan2(d[1], d[0]) == pytest.approx(HEADING, abs=0.03)


def test_still_frames_are_stance_without_motion():
    s = _walk()
    for side in (0, 1):
        still = still_frames(s.imu_acc[:, 2 + side], s.imu_ori[:, 2 + side],
                             s.insole_contact[:, side], FPS)
        assert not (still & (s.insole_contact[:, side] < 0.5)).any()
        speed = np.linalg.norm(velocities(s.truth["truth_joint_pos"][:, FOOT_JOINTS[side]],
                                          FPS), axis=-1)
        assert speed[still].max() < 0.1
        assert still.sum() > 0.3 * s.num_frames


def test_imu_only_stillness_measures_the_same_strides():
    s = _walk()
    with_insoles = session_odometry(s)
    imu_only = session_odometry(s, use_insoles=False)
    for a, b in zip(with_insoles, imu_only, strict=True):
        la = sorted(st.length_m for st in a.reliable_strides)
        lb = sorted(st.length_m for st in b.reliable_strides)
        assert len(la) == len(lb)
        np.testing.assert_allclose(la, lb, atol=0.02)


def test_zupt_velocity_removes_a_constant_bias_between_stances():
    T = 200
    t = np.arange(T) / FPS
    x = np.zeros((T, 3))
    move = (t > 1.0) & (t < 2.0)
    u = (t[move] - 1.0) / 1.0
    x[move, 0] = 0.8 * (u - np.sin(2 * np.pi * u) / (2 * np.pi))  # rest-to-rest, 0.8 m
    x[t >= 2.0, 0] = 0.8
    acc = np.zeros_like(x)
    acc[1:-1] = (x[2:] - 2 * x[1:-1] + x[:-2]) * FPS**2
    still = ~((t > 0.98) & (t < 2.02))
    bias = np.array([0.3, -0.2, 0.1])
    vel, swings = zupt_velocity(acc + bias, still, FPS)
    assert len(swings) == 1
    assert swings[0].drift_mps == pytest.approx(np.linalg.norm(bias) * 64 / FPS, rel=0.05)
    assert not vel[still].any()
    p = positions(vel, FPS)
    assert p[-1, 0] == pytest.approx(0.8, abs=0.01)
    assert np.abs(p[-1, 1:]).max() < 0.01


def test_a_foot_imu_that_reads_nothing_gives_no_reliable_stride():
    s = _walk()
    dead = foot_odometry(np.zeros((s.num_frames, 3)), s.imu_ori[:, 2], s.insole_contact[:, 0],
                         FPS)
    assert dead.strides and not dead.reliable_strides


@pytest.mark.parametrize(("args", "message"), [
    ((np.zeros((10, 2)), np.tile([1.0, 0, 0, 0], (10, 1)), np.ones(10)), "acc has shape"),
    ((np.zeros((10, 3)), np.tile([1.0, 0, 0, 0], (9, 1)), np.ones(10)), "ori has shape"),
    ((np.zeros((10, 3)), np.tile([1.0, 0, 0, 0], (10, 1)), np.ones((10, 2))),
     "contact has shape"),
    ((np.where(np.arange(30)[:, None] == 4, np.nan, 0.0) * np.ones((30, 3)),
      np.tile([1.0, 0, 0, 0], (30, 1)), np.ones(30)), "acc has non-finite values"),
    ((np.zeros((10, 3)), np.full((10, 4), np.nan), np.ones(10)), "ori has non-finite"),
])
def test_bad_input_raises_a_clear_error(args, message):
    with pytest.raises(ValueError, match=message):
        foot_odometry(*args, FPS)


def test_bad_rates_and_masks_are_rejected():
    with pytest.raises(ValueError, match="fps"):
        foot_odometry(np.zeros((10, 3)), np.tile([1.0, 0, 0, 0], (10, 1)), np.ones(10), 0.0)
    with pytest.raises(ValueError, match="still has shape"):
        zupt_velocity(np.zeros((10, 3)), np.ones((10, 2), bool), FPS)


# ---------------------------------------------------------------- fusion


def test_fusion_restores_the_walking_speed_of_a_wrongly_scaled_estimate():
    s = _walk()
    a, b = _steady(s)
    truth = s.truth["truth_root_pos"]
    truth_speed = np.linalg.norm(truth[b, :2] - truth[a, :2]) * FPS / (b - a)
    est = _truth_estimate(s, vel_scale=0.7)
    fused = fuse_odometry(est, s)

    def speed(e: KinematicEstimate) -> float:
        root = e.integrated_root(truth[0])
        return float(np.linalg.norm(root[b, :2] - root[a, :2]) * FPS / (b - a))

    assert speed(est) == pytest.approx(0.7 * truth_speed, rel=0.02)  # the test can fail
    assert speed(fused) == pytest.approx(truth_speed, rel=0.02)
    assert truth_speed == pytest.approx(SPEED, rel=0.05)
    # every stride: the corrected root progresses as the truth does
    root = fused.integrated_root(truth[0])
    strikes = sorted(k for side in (0, 1) for k, _ in contact_runs(s.insole_contact[:, side])
                     if k > 0)
    for k0, k1 in zip(strikes[1:-3], strikes[3:-1], strict=True):
        got = np.linalg.norm(root[k1, :2] - root[k0, :2])
        want = np.linalg.norm(truth[k1, :2] - truth[k0, :2])
        assert got == pytest.approx(want, rel=0.05)


def test_fusion_shifts_all_key_joints_alike_and_keeps_the_vertical_and_the_shape():
    s = _walk()
    est = _truth_estimate(s, vel_scale=0.7)
    fused = fuse_odometry(est, s)
    shift = fused.key_vel - est.key_vel
    assert np.abs(shift).max() > 0.1
    np.testing.assert_allclose(shift, np.broadcast_to(shift[:, :1], shift.shape), atol=1e-12)
    assert not shift[..., 2].any()
    # the correction is smooth: the within-stride shape is the estimate's
    assert np.abs(np.diff(shift[:, 0, :2], axis=0)).max() < 0.05
    for name in ("joint_rel", "leaf_rel", "global_quat", "local_quat"):
        np.testing.assert_array_equal(getattr(fused, name), getattr(est, name))


def test_an_accurate_estimate_is_left_nearly_alone():
    s = _walk()
    est = _truth_estimate(s)
    fused = fuse_odometry(est, s)
    a, b = _steady(s)
    err = np.linalg.norm(fused.root_vel[a:b, :2] - est.root_vel[a:b, :2], axis=-1)
    assert err.mean() < 0.03


def _unchanged(fused: KinematicEstimate, est: KinematicEstimate) -> None:
    """fused carries est's velocities and says that the network filled the whole path."""
    np.testing.assert_array_equal(fused.key_vel, est.key_vel)
    assert fused.network_filled == 1.0
    assert any("KinematicsNet alone" in n for n in fused.notes)


def test_standing_still_leaves_the_velocities_unchanged():
    s = _standing()
    est = _truth_estimate(s, vel_scale=0.7)
    est.key_vel[:, :, 0] += 0.05  # a drifting estimate
    _unchanged(fuse_odometry(est, s), est)
    feet = session_odometry(s)
    assert all(f is not None and not f.reliable_strides for f in feet)


def test_no_stance_leaves_the_velocities_unchanged():
    s = _copy(_walk(), insole_contact=np.zeros((_walk().num_frames, 2)))
    est = _truth_estimate(s, vel_scale=0.7)
    _unchanged(fuse_odometry(est, s), est)


def test_a_synthetic_or_dead_foot_imu_leaves_the_velocities_unchanged():
    s = _copy(_walk())
    s.meta.devices["right_foot"] = {"model": "modelled", "synthetic": True}
    est = _truth_estimate(s, vel_scale=0.7)
    _unchanged(fuse_odometry(est, s), est)
    acc = _walk().imu_acc.copy()
    acc[:, 3] = 0.0
    dead = _copy(_walk(), imu_acc=acc)
    _unchanged(fuse_odometry(est, dead), est)


def test_fusion_rejects_mismatched_or_non_finite_input():
    s = _walk()
    est = _truth_estimate(s)
    short = replace(est, key_vel=est.key_vel[:-5])
    with pytest.raises(ValueError, match="frames"):
        fuse_odometry(short, s)
    with pytest.raises(ValueError, match="Hz"):
        fuse_odometry(replace(est, fps=100.0), s)
    with pytest.raises(ValueError, match="key_vel has shape"):
        fuse_odometry(replace(est, key_vel=est.key_vel[:, :, :2]), s)
    feet = session_odometry(s)
    bad = est.root_vel.copy()
    bad[10, 0] = np.nan
    with pytest.raises(ValueError, match="root_vel has non-finite"):
        velocity_correction(bad, est.joint_rel[:, list(FOOT_JOINTS)], feet, FPS)
    with pytest.raises(ValueError, match="ankle_rel has shape"):
        velocity_correction(est.root_vel, est.joint_rel[:, :1], feet, FPS)


def test_a_short_region_inside_the_recording_is_fitted_and_fades_out():
    """One reliable stride per foot, 0.45 s from still to still, in the middle of 100 frames."""
    from services.sensors.odometry import FootOdometry, Stride

    T = 100
    feet = []
    for first in (20, 22):
        still = np.zeros(T, bool)
        still[first:first + 8] = still[first + 20:first + 28] = True
        pos = np.zeros((T, 3))
        pos[first + 20:, 0] = 0.5  # a 0.5 m step
        reliable = np.zeros(T, bool)
        reliable[first:first + 28] = True
        feet.append(FootOdometry(still=still, velocity=np.zeros((T, 3)), position=pos,
                                 reliable=reliable,
                                 strides=(Stride(first + 7, first + 20, np.array([0.5, 0.0]),
                                                 True),)))
    rel = np.zeros((T, 2, 3))
    corr = velocity_correction(np.zeros((T, 3)), rel, tuple(feet), FPS)
    assert corr is not None and corr.regions.tolist() == [[20, 49]]
    c = corr.velocity
    assert not c[:20].any() and not c[50:].any()
    assert c[20, 0] == 0.0 and c[49, 0] == 0.0  # zero at the region's ends
    # the root moves (about) as far as the planted feet say between the still runs
    C = np.concatenate([[0.0], np.cumsum(c[:-1, 0]) / FPS])
    assert C[44:48].mean() - C[22:28].mean() == pytest.approx(0.5, rel=0.15)


def _cut(s: Session, first: int, frames: int) -> Session:
    """Frames first .. first + frames − 1 of a session (time from 0), truth cut alike."""
    T = s.num_frames
    truth = {k: v[first:first + frames] if np.ndim(v) and np.shape(v)[0] == T else v
             for k, v in s.truth.items()}
    arrays = {n: getattr(s, n)[first:first + frames] for n in SESSION_ARRAYS}
    arrays["time"] = arrays["time"] - arrays["time"][0]
    return Session(**arrays, meta=s.meta.model_copy(deep=True), truth=truth)


def _path_ratio(e: KinematicEstimate, s: Session) -> float:
    truth = s.truth["truth_root_pos"]
    root = e.integrated_root(truth[0])
    return float(np.linalg.norm(root[-1, :2] - root[0, :2])
                 / np.linalg.norm(truth[-1, :2] - truth[0, :2]))


@pytest.mark.parametrize("first", [150, 171, 196, 223])
def test_a_2s_clip_cut_mid_stride_is_fused_from_its_first_to_its_last_frame(first):
    """2 s of the walk starting at several phases: the partial strides at both ends are
    integrated from the first stance backwards and from the last one onwards, so the whole
    path has the feet's length, and the network fills none of it."""
    s = _cut(_walk(), first, 120)
    c = s.insole_contact
    assert not (c[0].all() and c[-1].all())  # at least one foot swings at an end
    est = _truth_estimate(s, vel_scale=0.7)
    fused = fuse_odometry(est, s)
    assert _path_ratio(est, s) == pytest.approx(0.7, abs=0.01)  # the test can fail
    assert _path_ratio(fused, s) == pytest.approx(1.0, abs=0.03)
    assert fused.network_filled == 0.0 and not fused.notes
    feet = session_odometry(s)
    assert all(any(p.start == 0 or p.end == 119 for p in f.partial) for f in feet)


def test_without_the_partial_strides_the_network_fills_the_ends_and_the_notes_say_so():
    s = _cut(_walk(), 178, 120)
    est = _truth_estimate(s, vel_scale=0.7)
    left, right = session_odometry(s)
    bare = tuple(replace(f, partial=()) for f in (left, right))
    corr = velocity_correction(est.root_vel, est.joint_rel[:, list(FOOT_JOINTS)], bare, FPS)
    assert corr is not None
    covered = corr.covered(s.num_frames)
    assert not (covered[0] and covered[-1])  # no stance bounds an end
    kv = est.key_vel.copy()
    kv[:, :, :2] += corr.velocity[:, None]
    assert 0.03 < network_share(kv[:, 0, :2], covered) < 0.3
    assert _path_ratio(replace(est, key_vel=kv), s) < 0.97  # short of the truth
    full = velocity_correction(est.root_vel, est.joint_rel[:, list(FOOT_JOINTS)],
                               (left, right), FPS)
    assert full is not None and full.covered(s.num_frames).all()


def test_the_notes_give_the_share_the_network_filled():
    """A clip whose only foot stances are in its first half: the rest is the network's."""
    s = _cut(_walk(), 171, 160)
    contact = s.insole_contact.copy()
    contact[100:] = 0.0  # no stance detected after frame 100
    s = _copy(s, insole_contact=contact)
    fused = fuse_odometry(_truth_estimate(s, vel_scale=0.7), s)
    assert fused.network_filled is not None and 0.1 < fused.network_filled < 0.7
    assert len(fused.notes) == 1
    assert f"{100 * fused.network_filled:.1f} % of the path" in fused.notes[0]


def test_the_runs_quality_notes_say_how_much_of_the_path_the_network_filled(tmp_path):
    from services import pipeline
    from services.sensors.format import write_session

    s = _cut(_walk(), 171, 160)
    contact = s.insole_contact.copy()
    contact[100:] = 0.0  # no stance detected after frame 100: the network's velocity there
    path = write_session(_copy(s, insole_contact=contact), tmp_path / "clip.npz")
    ctx = pipeline.Context(session_path=path)
    for name, fn in pipeline.STAGES:
        if name in ("validate", "kinematics", "analysis"):
            fn(ctx, lambda _fraction: None)
    filled = ctx.metrics["kinematics"]["network_filled"]
    assert 0.05 < filled < 0.9
    assert ctx.metrics["gait"]["notes"][0] == ctx.metrics["kinematics"]["notes"][0]
    assert f"{100 * filled:.1f} % of the path" in ctx.metrics["gait"]["notes"][0]
