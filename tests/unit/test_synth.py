"""Virtual sensors and the noise model: signals against independent physics and statistics."""

from __future__ import annotations

import numpy as np
import pytest
from pydantic import ValidationError

from services import signals
from services.body import rotations as rot
from services.body.anthropometry import com_local, segment_masses
from services.body.skeleton import SENSOR_SEGMENTS, Skeleton, sole_points
from services.motion.clip import Motion
from services.motion.procedural import generate_motion
from services.motion.soles import sole_world
from services.sensors import synth
from services.sensors.noise import NoiseModel

FPS = 60.0
HEIGHT = 1.75
MASS = 72.0
SKEL = Skeleton(HEIGHT)


def _rest(T: int) -> np.ndarray:
    return np.tile(rot.identity_quat((24,)), (T, 1, 1))


def _standing_root(T: int) -> np.ndarray:
    return np.tile([0.0, 0.0, SKEL.rest_root_height], (T, 1))


def _squat_sway(T: int) -> Motion:
    """Knees bend and straighten (feet kept flat and on the spot) while the trunk sways."""
    t = np.arange(T) / FPS
    theta = 0.5 * (1 - np.cos(2 * np.pi * 0.5 * t))  # 0 … 1 rad, 2 s period
    q = _rest(T)
    for hip, knee, ankle in ((1, 4, 7), (2, 5, 8)):
        q[:, hip] = rot.axis_angle_to_quat(np.outer(theta, [0.0, -1.0, 0.0]))
        q[:, knee] = rot.axis_angle_to_quat(np.outer(2 * theta, [0.0, 1.0, 0.0]))
        q[:, ankle] = rot.axis_angle_to_quat(np.outer(theta, [0.0, -1.0, 0.0]))
    q[:, 3] = rot.axis_angle_to_quat(np.outer(0.2 * np.sin(2 * np.pi * 0.7 * t), [1.0, 0, 0]))
    pos0, _ = SKEL.fk(q, np.zeros((T, 3)))
    root = np.array([0.0, 0.0, SKEL.ankle_height]) - pos0[:, [7, 8]].mean(axis=1)
    return Motion(FPS, root, q, HEIGHT, MASS, contact=np.ones((T, 2)))


def _gait_contact(T: int) -> np.ndarray:
    """Alternating stances of 0.65 s every 1.1 s (0.1 s double support) plus a flight phase."""
    t = np.arange(T) / FPS
    period, stance = 1.1, 0.65
    left = (t % period) < stance
    right = ((t + period / 2) % period) < stance
    c = np.stack([left, right], axis=1).astype(float)
    c[(t > 3.0) & (t < 3.2)] = 0.0  # a short flight
    return c


def _walk(T: int) -> Motion:
    t = np.arange(T) / FPS
    root = _standing_root(T)
    root[:, 0] = 1.2 * t
    root[:, 1] = 0.03 * np.sin(np.pi / 1.1 * t)  # sway toward the stance foot
    root[:, 2] += 0.02 * np.cos(2 * np.pi / 0.55 * t)
    return Motion(FPS, root, _rest(T), HEIGHT, MASS, contact=_gait_contact(T))


def _clean(motion: Motion) -> dict[str, np.ndarray]:
    return synth.virtual_sensors(motion, noise=None, rng=np.random.default_rng(0))


# ---------------------------------------------------------------- orientation and acceleration


def test_orientation_is_the_segment_rotation_without_noise() -> None:
    rng = np.random.default_rng(3)
    T = 50
    q = rot.axis_angle_to_quat(rng.normal(0, 0.6, (T, 24, 3)))
    motion = Motion(FPS, rng.normal(0, 1, (T, 3)), q, HEIGHT, MASS)
    ori = _clean(motion)["imu_ori"]
    _, glob = SKEL.fk(q, motion.root_pos)
    err = rot.quat_geodesic(ori, glob[:, list(SENSOR_SEGMENTS)])
    assert ori.shape == (T, 4, 4)
    assert err.max() < 1e-9
    rest = _clean(Motion(FPS, _standing_root(5), _rest(5), HEIGHT, MASS))["imu_ori"]
    np.testing.assert_allclose(rest, np.broadcast_to([1.0, 0, 0, 0], rest.shape), atol=1e-12)


def test_acceleration_matches_the_analytic_second_derivative_of_a_sinusoid() -> None:
    T, A, f = 600, 0.1, 1.5
    w = 2 * np.pi * f
    t = np.arange(T) / FPS
    root = _standing_root(T)
    root[:, 0] += A * np.sin(w * t)
    root[:, 2] += 0.5 * A * np.cos(w * t)
    acc = _clean(Motion(FPS, root, _rest(T), HEIGHT, MASS))["imu_acc"]
    exact = np.stack([-A * w**2 * np.sin(w * t), 0 * t, -0.5 * A * w**2 * np.cos(w * t)], -1)
    h = 4 / FPS
    gain = np.sinc(w * h / 2 / np.pi) ** 2  # the ±4-frame difference's low-pass factor
    inner = slice(4, T - 4)
    for s in range(4):  # every sensor point moves with the root
        np.testing.assert_allclose(acc[inner, s], gain * exact[inner], atol=1e-6)
        smoothing_err = (1 - gain) * A * w**2
        assert np.abs(acc[:, s] - exact).max() <= smoothing_err + 0.02 * A * w**2
    assert 0.95 < gain < 1.0  # the smoothing error is a few percent at 1.5 Hz


def test_acceleration_of_a_spinning_forearm_is_centripetal() -> None:
    T, w = 300, 4.0
    t = np.arange(T) / FPS
    q = _rest(T)
    q[:, 18] = rot.quat_about_z(w * t)  # left elbow spins about the vertical
    acc = _clean(Motion(FPS, _standing_root(T), q, HEIGHT, MASS))["imu_acc"]
    r = np.linalg.norm(SKEL.offsets[20][:2])
    gain = np.sinc(w * 4 / FPS / 2 / np.pi) ** 2
    mag = np.linalg.norm(acc[4:-4, 0], axis=-1)
    np.testing.assert_allclose(mag, gain * w**2 * r, rtol=1e-6)
    np.testing.assert_allclose(acc[:, 1:], 0.0, atol=1e-9)  # other sensors stand still


def test_second_difference_edges_and_errors() -> None:
    t = np.arange(20) / FPS
    x = 3.0 * t**2  # constant second derivative 6: every stride is exact
    np.testing.assert_allclose(signals.second_difference(x, FPS), 6.0, rtol=1e-9)
    assert signals.acc_stride(60.0) == 4 and signals.acc_stride(120.0) == 8
    with pytest.raises(ValueError, match="at least 3 frames"):
        signals.second_difference(x[:2], FPS)
    with pytest.raises(ValueError, match="at least 3"):
        _clean(Motion(FPS, _standing_root(2), _rest(2), HEIGHT, MASS))


# ---------------------------------------------------------------- insoles


def _independent_vgrf(motion: Motion) -> np.ndarray:
    """m (g + a_com,z) from FK, de Leva masses and the ±4-frame second difference (inner)."""
    skel = motion.skeleton
    pos, glob = skel.fk(motion.local_quat, motion.root_pos)
    seg = pos + rot.quat_apply(glob, np.broadcast_to(com_local(skel), pos.shape))
    m = segment_masses(motion.mass_kg)
    com_z = (seg[..., 2] * m).sum(-1) / m.sum()
    dt = 4 / FPS
    a_z = (com_z[:-8] + com_z[8:] - 2 * com_z[4:-4]) / dt**2
    return motion.mass_kg * (9.81 + a_z)


def _gait(seed: int) -> Motion:
    return generate_motion(seed, 20.0, FPS)


@pytest.mark.parametrize(
    "make",
    [_squat_sway, _walk, lambda n: _gait(1), lambda n: _gait(2)],
    ids=["squat", "walk", "procedural-1", "procedural-2"],
)
def test_summed_vgrf_balances_the_com_acceleration(make) -> None:
    motion = make(540)
    grf = _clean(motion)["insole_grf"]
    expected = _independent_vgrf(motion)
    total = grf[4:-4].sum(-1)
    touching = motion.contact[4:-4].any(-1) > 0.5
    pushing = touching & (expected > 0)
    assert pushing.sum() > 0.98 * touching.sum() > 400
    np.testing.assert_allclose(total[pushing], expected[pushing], rtol=0.01)
    assert np.all(total[~pushing] == 0.0)  # in the air, or the CoM falls faster than g
    weight = motion.mass_kg * 9.81
    assert np.ptp(expected) > 0.2 * weight  # the motion really accelerates the CoM


def test_vgrf_split_follows_the_contacts_and_is_smooth() -> None:
    motion = _walk(540)
    grf = _clean(motion)["insole_grf"]
    c = motion.contact > 0.5
    single_l = c[:, 0] & ~c[:, 1]
    single_r = c[:, 1] & ~c[:, 0]
    assert np.all(grf[~c] == 0.0)
    assert np.all(grf[single_l, 1] == 0) and np.all(grf[single_l, 0] > 0)
    assert np.all(grf[single_r, 0] == 0) and np.all(grf[single_r, 1] > 0)
    double = c.all(-1)
    assert double.sum() > 20 and np.all(grf[double] > 0)
    bw = MASS * 9.81
    handovers = 0
    for side in range(2):  # weight is taken up and released gradually, not in one step
        for a, b in signals.contact_runs(c[:, side]):
            for edge in (a, b):
                if 0 < edge < len(c) - 1 and c[edge, 1 - side]:
                    assert grf[edge, side] < 0.1 * bw
                    handovers += 1
    assert handovers >= 8
    jumps = np.abs(np.diff(grf, axis=0))[c[1:] & c[:-1]]
    assert jumps.max() < 0.3 * bw  # a 0.1 s double support hands over ~1 BW in 6 frames


def test_cop_travels_heel_to_toe_through_each_stance() -> None:
    motion = _walk(540)
    cop = _clean(motion)["insole_cop"]
    c = motion.contact > 0.5
    assert np.all(cop[~c] == 0.0)
    checked = 0
    for side in range(2):
        pts = sole_points(SKEL, side)
        heel_x = pts["heel"][0]
        toe_x = (SKEL.offsets[11 if side else 10] + pts["toe"])[0]
        for a, b in signals.contact_runs(c[:, side]):
            if a == 0 or b == len(c) - 1:
                continue
            x = cop[a : b + 1, side, 0]
            assert np.all(np.diff(x) > 0), "CoP must move forward every frame"
            assert abs(x[0] - heel_x) < 0.03  # heel-strike near the heel
            assert abs(x[-1] - toe_x) < 1e-9  # toe-off under the toe tip
            assert np.abs(cop[a : b + 1, side, 1]).max() < 0.06  # small lateral motion
            checked += 1
    assert checked >= 6


def test_procedural_gait_cop_rolls_with_the_foot() -> None:
    from services.motion.activities import BackwardSteps, Stand
    from services.motion.gait_params import Subject
    from services.motion.procedural import generate

    backward_steps = generate([Stand(0.5), BackwardSteps(steps=5), Stand(0.5)],
                              Subject(1.7, 70.0), FPS)
    forward = backward = 0
    for motion in (_gait(0), _gait(6), _gait(15), backward_steps):
        cop = _clean(motion)["insole_cop"]
        skel = motion.skeleton
        pos, glob = motion.global_pose()
        soles = sole_world(skel, pos, glob)
        c = motion.contact > 0.5
        for side in range(2):
            pts = sole_points(skel, side)
            toe_x = (skel.offsets[11 if side else 10] + pts["toe"])[0]
            lead = soles[:, side, 0, 2] - soles[:, side, 1, 2]  # heel height above the ball
            loaded_heel_up = c[:, side] & (lead > synth.ROCKER_LIFT_M)
            assert np.all(cop[loaded_heel_up, side, 0] >= pts["ball"][0] - 1e-9)
            for a, b in signals.contact_runs(c[:, side]):
                x = cop[a : b + 1, side, 0]
                if a > 0 and b < len(c) - 1 and lead[a] < -0.01 and lead[b] > 0.01:
                    assert np.all(np.diff(x) >= -1e-12)  # heel strike … toe off: forward
                    assert abs(x[0] - pts["heel"][0]) < 0.03 and abs(x[-1] - toe_x) < 1e-9
                    forward += 1
                elif a > 0 and b < len(c) - 1 and lead[a] > 0.01 and lead[b] < -0.01:
                    assert np.all(np.diff(x) <= 1e-12)  # a backward step rolls toe → heel
                    backward += 1
    assert forward > 30 and backward >= 1


def test_standing_cop_rests_at_midfoot() -> None:
    motion = Motion(FPS, _standing_root(120), _rest(120), HEIGHT, MASS)
    out = _clean(motion)
    assert np.all(out["insole_contact"] == 1.0)
    for side in range(2):
        start, end = synth.insole_axis(SKEL, side)
        mid = (start + end) / 2 + [0.0, synth.COP_LATERAL_FRAC * 0.045 * SKEL.scale]
        np.testing.assert_allclose(
            out["insole_cop"][:, side], np.broadcast_to(mid, (120, 2)), atol=1e-12
        )
    # symmetric stance: each foot carries half the weight when the CoM is centred
    np.testing.assert_allclose(out["insole_grf"].sum(-1), MASS * 9.81, rtol=1e-9)


def test_contact_detection_from_height_and_speed() -> None:
    T = 60
    standing = _clean(Motion(FPS, _standing_root(T), _rest(T), HEIGHT, MASS))
    assert np.all(standing["insole_contact"] == 1)
    lifted = _standing_root(T) + [0, 0, 0.2]
    assert np.all(_clean(Motion(FPS, lifted, _rest(T), HEIGHT, MASS))["insole_contact"] == 0)
    sliding = _standing_root(T)
    sliding[:, 0] = 1.0 * np.arange(T) / FPS  # 1 m/s on the floor is not a stance
    assert np.all(_clean(Motion(FPS, sliding, _rest(T), HEIGHT, MASS))["insole_contact"] == 0)
    q = _rest(T)
    q[:, 2] = rot.axis_angle_to_quat(np.tile([0.0, -0.8, 0.0], (T, 1)))  # right thigh raised
    one = _clean(Motion(FPS, _standing_root(T), q, HEIGHT, MASS))
    assert np.all(one["insole_contact"][:, 0] == 1) and np.all(one["insole_contact"][:, 1] == 0)
    np.testing.assert_allclose(one["insole_grf"][:, 0], MASS * 9.81, rtol=1e-9)


# ---------------------------------------------------------------- noise


def _still_arrays(T: int, grf: float = 0.0) -> dict[str, np.ndarray]:
    return {
        "time": np.arange(T) / FPS,
        "imu_ori": np.tile(rot.identity_quat((4,)), (T, 1, 1)),
        "imu_acc": np.zeros((T, 4, 3)),
        "insole_grf": np.full((T, 2), grf),
        "insole_cop": np.zeros((T, 2, 2)),
        "insole_contact": np.ones((T, 2)),
    }


_OFF = {k: 0.0 for k in NoiseModel.model_fields}


def _only(**kw: float) -> NoiseModel:
    return NoiseModel(**{**_OFF, **kw})


def test_no_noise_gives_the_exact_signals_and_draws_nothing() -> None:
    motion = _walk(120)
    rng = np.random.default_rng(5)
    before = rng.bit_generator.state
    out = synth.virtual_sensors(motion, noise=None, rng=rng)
    clean, _ = synth.clean_signals(motion)
    assert rng.bit_generator.state == before
    for k in synth.SENSOR_KEYS:
        assert np.array_equal(out[k], clean[k]), k
    zero = _only().apply(clean, np.random.default_rng(1))  # all terms off: only copies
    for k in synth.SENSOR_KEYS:
        np.testing.assert_allclose(zero[k], clean[k], atol=1e-12, err_msg=k)


def test_accelerometer_white_noise_and_bias_walk_statistics() -> None:
    T, dt = 6000, 1 / FPS
    clean = _still_arrays(T)
    white = _only(acc_white=0.05).apply(clean, np.random.default_rng(0))["imu_acc"]
    assert abs(white.std() / 0.05 - 1) < 0.03 and abs(white.mean()) < 0.002
    bias = _only(acc_bias_rw=0.02).apply(clean, np.random.default_rng(1))["imu_acc"]
    np.testing.assert_array_equal(bias[0], 0.0)
    steps = np.diff(bias, axis=0)
    assert abs(steps.std() / (0.02 * np.sqrt(dt)) - 1) < 0.03
    walk = _only(mount_rw_m_rt_s=0.002).apply(clean, np.random.default_rng(2))["imu_acc"]
    h = 4 * dt  # the mounting walk's position, seen through the ±4-frame difference
    assert abs(walk[4:-4].std() / (np.sqrt(2 * 4 * dt) * 0.002 / h**2) - 1) < 0.05
    still = _only(mount_offset_m=0.01).apply(clean, np.random.default_rng(3))["imu_acc"]
    np.testing.assert_allclose(still, 0.0, atol=1e-9)  # a fixed offset on a still segment


def test_misalignment_and_drift_statistics() -> None:
    deg = np.pi / 180
    comps = []
    for seed in range(300):
        clean = _still_arrays(3)
        noisy = _only(misalign_deg=2.0).apply(clean, np.random.default_rng(seed))["imu_ori"]
        comps.append(rot.quat_to_axis_angle(noisy[0]))
    comps = np.concatenate(comps)
    assert abs(comps.std() / (2.0 * deg) - 1) < 0.05 and abs(comps.mean()) < 0.1 * deg

    T, dt = 6000, 1 / FPS
    clean = _still_arrays(T)
    out = _only(drift_yaw_deg_rt_s=0.5).apply(clean, np.random.default_rng(9))
    aa = rot.quat_to_axis_angle(out["imu_ori"])
    np.testing.assert_allclose(aa[..., :2], 0.0, atol=1e-12)
    assert abs(np.diff(aa[..., 2], axis=0).std() / (0.5 * deg * np.sqrt(dt)) - 1) < 0.03
    np.testing.assert_allclose(out["imu_acc"], 0.0, atol=1e-12)  # yaw drift leaks no gravity
    tilt = _only(drift_tilt_deg_rt_s=0.5).apply(clean, np.random.default_rng(9))
    leak = rot.quat_apply(tilt["imu_ori"], np.array([0, 0, 9.81])) - [0, 0, 9.81]
    np.testing.assert_allclose(tilt["imu_acc"], leak, atol=1e-9)  # tilt error leaks gravity


def test_insole_noise_statistics() -> None:
    gains = []
    for seed in range(300):
        out = _only(grf_gain=0.03).apply(_still_arrays(10, 700.0), np.random.default_rng(seed))
        g = out["insole_grf"] / 700.0 - 1
        assert np.ptp(g, axis=0).max() < 1e-12  # one gain per foot and sequence
        gains.append(g[0])
    assert abs(np.std(gains) / 0.03 - 1) < 0.06
    clean = _still_arrays(6000, 700.0)
    clean["insole_contact"][::2, 1] = 0.0  # right foot airborne on even frames
    out = _only(grf_white_n=5.0, cop_white_m=0.003).apply(clean, np.random.default_rng(4))
    assert abs((out["insole_grf"] - 700.0).std() / 5.0 - 1) < 0.03
    on = clean["insole_contact"] > 0.5
    assert abs(out["insole_cop"][on].std() / 0.003 - 1) < 0.03
    assert np.all(out["insole_cop"][~on] == 0.0)
    assert np.array_equal(out["insole_contact"], clean["insole_contact"])  # no flicker
    low = _only(grf_white_n=5.0).apply(_still_arrays(1000, 0.0), np.random.default_rng(4))
    assert low["insole_grf"].min() == 0.0  # never negative


def test_noise_model_rejects_bad_parameters_and_arrays() -> None:
    with pytest.raises(ValidationError, match="acc_white"):
        NoiseModel(acc_white=-1.0)
    with pytest.raises(ValidationError, match="gyro"):
        NoiseModel(gyro=0.1)
    arrays = _still_arrays(10)
    arrays["imu_acc"] = np.zeros((10, 4))
    with pytest.raises(ValueError, match="imu_acc has shape"):
        NoiseModel().apply(arrays, np.random.default_rng(0))
    with pytest.raises(ValueError, match="insole_cop"):
        NoiseModel().apply(
            {k: v for k, v in _still_arrays(5).items() if k != "insole_cop"},
            np.random.default_rng(0),
        )


def test_watch_and_foot_mounts_sit_further_off_than_the_generic_offset() -> None:
    """A constant offset r on a rotating segment adds ω × (ω × r) + α × r: with the wrist and
    foot mount terms on, the spin acceleration of those sensors grows with their settings."""
    T = 600
    clean = _still_arrays(T)
    w = 2.0 * np.pi * 1.0  # 1 Hz spin about z
    spin = rot.quat_about_z(w * np.arange(T) / FPS)
    clean["imu_ori"] = np.repeat(spin[:, None], 4, axis=1)
    rms = []
    for kw in ({"wrist_mount_m": 0.02}, {"foot_mount_m": 0.02}):
        acc = np.stack([_only(**kw).apply(clean, np.random.default_rng(s))["imu_acc"]
                        for s in range(40)])
        rms.append(np.sqrt((acc[:, 20:-20] ** 2).mean(axis=(0, 1, 3))))
    wrist, foot = rms
    assert wrist[2:].max() < 1e-9 < wrist[:2].min()  # only the watches move off the point
    assert foot[:2].max() < 1e-9 < foot[2:].min()
    # |ω² r_xy| with r ~ N(0, 2 cm) per axis: rms ≈ ω² · 0.02 (times sinc² of the difference)
    assert 0.5 * w**2 * 0.02 < wrist[:2].mean() < 1.2 * w**2 * 0.02


def test_strap_rotation_turns_only_the_watches() -> None:
    comps = np.concatenate([
        rot.quat_to_axis_angle(_only(wrist_misalign_deg=4.0).apply(
            _still_arrays(3), np.random.default_rng(s))["imu_ori"][0])[None]
        for s in range(300)])
    assert np.abs(comps[:, 2:]).max() < 1e-12
    assert abs(comps[:, :2].std() / np.radians(4.0) - 1) < 0.06


def test_pod_rotation_turns_only_the_feet_and_their_heading() -> None:
    from services.kinematics.features import heading_yaw

    comps, yaw = [], []
    for s in range(300):
        ori = _only(foot_misalign_deg=6.0).apply(_still_arrays(3), np.random.default_rng(s))[
            "imu_ori"]
        comps.append(rot.quat_to_axis_angle(ori[0])[None])
        yaw.append(heading_yaw(ori)[0])
    comps = np.concatenate(comps)
    assert np.abs(comps[:, :2]).max() < 1e-12
    assert abs(comps[:, 2:].std() / np.radians(6.0) - 1) < 0.06
    # the heading frame, the feet's mean forward axis, turns by about 6° / √2
    assert 0.8 < np.std(yaw) / (np.radians(6.0) / np.sqrt(2.0)) < 1.2


def test_skin_motion_follows_the_segment_and_settles() -> None:
    """A step in the segment's acceleration rings the soft tissue at SKIN_HZ and settles to a
    sag proportional to skin_m_per_g; a still sensor has none."""
    from services.sensors import noise

    T = 240
    assert np.abs(_only(skin_m_per_g=0.002).apply(_still_arrays(T), np.random.default_rng(0))
                  ["imu_acc"]).max() < 1e-12
    acc = np.zeros((T, 4, 3))
    acc[60:, :, 0] = 9.81  # 1 g forward from 1 s on
    disp = noise._skin_displacement(acc, 0.002, FPS, np.random.default_rng(1))
    sag = disp[-1, :, 0]
    assert np.all(sag <= 0.0) and 0.0002 < np.abs(sag).mean() < 0.006  # |N(0, 2 mm)| per g
    assert np.allclose(disp[:60], 0.0) and np.allclose(disp[-20:, :, 1:], 0.0)
    overshoot = np.abs(disp[60:90, :, 0]).max(axis=0) / np.maximum(np.abs(sag), 1e-12)
    assert np.all(overshoot > 1.05)  # under-damped: it rings before it settles
    arrays = _still_arrays(T)
    arrays["imu_acc"] = acc
    out = _only(skin_m_per_g=0.002).apply(arrays, np.random.default_rng(2))
    assert np.abs(out["imu_acc"] - acc)[:, :, 0].max() > 0.1  # the ringing reaches the sensor
    assert np.degrees(rot.quat_geodesic(out["imu_ori"][-1], arrays["imu_ori"][-1])).max() > 0.1


def test_insole_saturation_and_drift() -> None:
    T = 3000
    clean = _still_arrays(T, 0.0)
    clean["insole_grf"][:, 0] = 700.0 * (1.0 + np.sin(np.arange(T) / 10.0))  # peaks at 1400 N
    sat = _only(grf_saturation_prob=1.0).apply(clean, np.random.default_rng(0))["insole_grf"]
    top = sat[:, 0].max()
    assert 0.75 * 1400.0 - 1e-6 <= top <= 0.95 * 1400.0 + 1e-6
    below = clean["insole_grf"][:, 0] < top
    np.testing.assert_allclose(sat[below, 0], clean["insole_grf"][below, 0])
    never = _only(grf_saturation_prob=0.0).apply(clean, np.random.default_rng(0))
    np.testing.assert_allclose(never["insole_grf"], clean["insole_grf"])
    flat = _still_arrays(T, 700.0)
    drift = _only(grf_drift_n_rt_s=2.0).apply(flat, np.random.default_rng(3))["insole_grf"]
    steps = np.diff(drift - 700.0, axis=0)
    assert abs(steps.std() / (2.0 * np.sqrt(1 / FPS)) - 1) < 0.05
    gain = _only(grf_gain_drift_rt_s=0.01).apply(flat, np.random.default_rng(4))["insole_grf"]
    assert abs(np.diff(gain / 700.0, axis=0).std() / (0.01 * np.sqrt(1 / FPS)) - 1) < 0.05
