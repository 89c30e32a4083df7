"""DynamicsNet environment: reference, terrain and height map, state difference, physics env,
rewards and termination, tracking episodes, vectorised workers."""

from __future__ import annotations

import functools

import mujoco
import numpy as np
import pytest

from services.body import humanoid as hum
from services.body import rotations as rot
from services.body.skeleton import KEY_JOINTS, NUM_JOINTS, SENSOR_SEGMENTS, Skeleton
from services.dynamics import env as denv
from services.dynamics import rewards as drew
from services.dynamics import tracking as dtrack
from services.dynamics.amp import FRAME_DIM, frame_features
from services.dynamics.reference import (
    EstFrame,
    Reference,
    Truth,
    TruthFrame,
    qpos_from_pose,
    qvel_from_sequence,
    standing_reference,
    target_angles,
)
from services.dynamics.state_difference import (
    DIFF_DIM,
    DIFF_SLICES,
    heading_matrix,
    sixd,
    state_difference,
    yaw_of,
)
from services.dynamics.terrain import MAP_SIZE, Terrain, height_map, map_points
from services.dynamics.vec_env import VecEnv, split_indices
from services.motion.clip import Motion

HEIGHT, MASS = 1.75, 70.0
FPS = 60.0
H = hum.HINGE_NAMES.index


# ---------------------------------------------------------------------------------------------
# Fixtures and helpers
# ---------------------------------------------------------------------------------------------


def _motion(T: int, pose, root_xy_vel=(0.0, 0.0), yaw_rate: float = 0.0) -> Motion:
    """A motion whose hinge angles are pose(angles, t) with the soles on the floor."""
    ang = np.zeros((T, hum.NUM_HINGES))
    for i in range(T):
        pose(ang[i], i / FPS)
    t = np.arange(T) / FPS
    local = rot.identity_quat((T, NUM_JOINTS))
    local[:, 0] = rot.quat_about_z(yaw_rate * t)
    local[:, 1:] = rot.euler_xyz_to_quat(ang.reshape(T, 23, 3))
    skel = Skeleton(HEIGHT)
    root = np.zeros((T, 3))
    root[:, 0], root[:, 1] = root_xy_vel[0] * t, root_xy_vel[1] * t
    root[:, 2] = skel.rest_root_height
    pos, _ = skel.fk(local, root)
    root[:, 2] -= pos[:, [7, 8], 2].min(axis=1) - skel.ankle_height
    return Motion(FPS, root, local, HEIGHT, MASS)


def _arms_down(a: np.ndarray, t: float) -> None:
    a[H("left_shoulder_x")], a[H("right_shoulder_x")] = np.deg2rad(-75.0), np.deg2rad(75.0)


def _sway(a: np.ndarray, t: float) -> None:
    _arms_down(a, t)
    w = 2.0 * np.pi * 0.8
    a[H("left_elbow_z")] = np.deg2rad(-40.0 + 30.0 * np.sin(w * t))
    a[H("right_knee_y")] = np.deg2rad(20.0 + 15.0 * np.sin(w * t + 1.0))
    a[H("spine1_y")] = np.deg2rad(10.0 * np.sin(w * t))
    a[H("neck_z")] = np.deg2rad(20.0 * np.cos(w * t))


@pytest.fixture(scope="module")
def standing() -> Reference:
    """2 s of quiet standing, arms down (truth = estimate)."""
    ref = standing_reference(HEIGHT, MASS, seconds=2.0)
    same = Reference.from_motion(_motion(121, _arms_down))
    np.testing.assert_allclose(ref.truth.joint_pos, same.truth.joint_pos, atol=1e-12)
    return ref


@pytest.fixture(scope="module")
def moving() -> Reference:
    """1 s of limbs moving while the body walks forward and turns (kinematic checks)."""
    return Reference.from_motion(_motion(61, _sway, (0.8, 0.2), 0.6), name="moving")


@pytest.fixture(scope="module")
def env() -> denv.HumanoidEnv:
    return denv.HumanoidEnv(HEIGHT, MASS)


def _random_state(rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """A random in-range pose (qpos) and velocity (qvel)."""
    qpos = np.zeros(hum.NQ)
    qpos[:3] = rng.uniform(-1.0, 1.0, 3) + [0.0, 0.0, 1.5]
    qpos[3:7] = rot.quat_normalize(rng.normal(size=4))
    qpos[hum.QPOS_HINGE_ADR] = rng.uniform(0.8 * hum.JOINT_RANGE[:, 0], 0.8 * hum.JOINT_RANGE[:, 1])
    return qpos, rng.normal(0.0, 0.7, hum.NV)


def _est_from_mujoco(env: denv.HumanoidEnv) -> EstFrame:
    """An estimate equal to the simulated state, computed independently of SimState: positions
    and rotations by Skeleton.fk, velocities by mj_objectVelocity."""
    d = env.data
    local, root = hum.qpos_to_pose(d.qpos)
    pos, gq = Skeleton(HEIGHT).fk(local, root)
    vel = np.zeros((NUM_JOINTS, 6))
    for j in range(NUM_JOINTS):
        mujoco.mj_objectVelocity(env.model, d, mujoco.mjtObj.mjOBJ_XBODY, int(hum.BODY_ID[j]),
                                 vel[j], 0)
    seg = list(SENSOR_SEGMENTS)
    return EstFrame(pos - pos[0], gq[seg], vel[seg, :3], vel[list(KEY_JOINTS), 3:])


def _rotate_state(qpos: np.ndarray, qvel: np.ndarray, yaw: float, shift: np.ndarray
                  ) -> tuple[np.ndarray, np.ndarray]:
    """The same state turned by `yaw` about world z and moved by `shift`."""
    q = rot.quat_about_z(np.float64(yaw))
    qp, qv = qpos.copy(), qvel.copy()
    qp[:3] = rot.quat_apply(q, qpos[:3]) + shift
    qp[3:7] = rot.quat_mul(q, qpos[3:7])
    qv[:3] = rot.quat_apply(q, qvel[:3])  # world-frame linear velocity; the angular is local
    return qp, qv


def _rotate_est(est: EstFrame, yaw: float) -> EstFrame:
    q = rot.quat_about_z(np.float64(yaw))
    return EstFrame(rot.quat_apply(q, est.joint_rel), rot.quat_mul(q, est.sensor_quat),
                    rot.quat_apply(q, est.sensor_ang_vel), rot.quat_apply(q, est.key_vel))


# ---------------------------------------------------------------------------------------------
# Reference
# ---------------------------------------------------------------------------------------------


def test_target_angles_are_in_range_and_reproduce_the_pose(moving: Reference) -> None:
    for t in (0, 17, 60):
        a = target_angles(moving, t)
        assert a.shape == (hum.NUM_HINGES,)
        assert np.all(a >= hum.JOINT_RANGE[:, 0]) and np.all(a <= hum.JOINT_RANGE[:, 1])
        back = rot.euler_xyz_to_quat(a.reshape(23, 3))
        assert rot.quat_geodesic(back, moving.local_quat[t, 1:]).max() < 1e-9
    outside = np.zeros(hum.NUM_HINGES)
    outside[H("left_knee_y")] = np.deg2rad(170.0)  # beyond the 150° knee limit
    local = np.concatenate([rot.identity_quat((1,)), rot.euler_xyz_to_quat(outside.reshape(23, 3))])
    qpos = qpos_from_pose(np.zeros(3), local)
    assert qpos[hum.QPOS_HINGE_ADR[H("left_knee_y")]] == pytest.approx(np.deg2rad(150.0))
    with pytest.raises(ValueError, match="frame"):
        target_angles(moving, moving.num_frames)


def test_qvel_from_sequence_matches_body_velocities(moving: Reference, env) -> None:
    """Reference-state init velocities reproduce the motion's finite-difference velocities."""
    tr = moving.truth
    qvel = qvel_from_sequence(tr.root_pos, tr.local_quat, FPS)
    assert qvel.shape == (moving.num_frames, hum.NV)
    for t in (10, 30, 45):
        s = env.reset(None, qpos=moving.truth_qpos[t], qvel=qvel[t])
        np.testing.assert_allclose(s.body_pos, tr.joint_pos[t], atol=1e-9)
        np.testing.assert_allclose(s.body_lin_vel, moving.truth_lin_vel[t], atol=0.03)
        np.testing.assert_allclose(s.body_ang_vel, moving.truth_ang_vel[t], atol=0.03)
        assert np.abs(s.body_lin_vel[0, :2] - [0.8, 0.2]).max() < 1e-6  # the root's walk
    with pytest.raises(ValueError, match="fps"):
        qvel_from_sequence(tr.root_pos, tr.local_quat, 0.0)


def test_reference_from_a_session_and_estimate(moving: Reference) -> None:
    from services.dynamics.reference import perfect_estimate
    from services.sensors.synth import motion_to_session

    motion = _motion(61, _sway, (0.8, 0.2), 0.6)
    session = motion_to_session(motion, None, np.random.default_rng(0))
    est = perfect_estimate(motion.root_pos, motion.local_quat, HEIGHT, FPS)
    ref = Reference.from_estimate(est, session, name="s")
    assert ref.has_truth and ref.num_frames == 61
    np.testing.assert_allclose(ref.sensors, moving.sensors, atol=1e-6)
    np.testing.assert_allclose(ref.truth.joint_pos, moving.truth.joint_pos, atol=1e-12)
    np.testing.assert_allclose(ref.joint_rel, moving.joint_rel, atol=1e-12)
    np.testing.assert_array_equal(ref.insole_grf, session.insole_grf)
    assert not Reference.from_estimate(est, session, with_truth=False).has_truth
    # Without truth, init comes from the estimate: its velocities, its root speed.
    qpos, qvel, from_truth = Reference.from_estimate(est, session, with_truth=False).init_state(30)
    assert not from_truth
    np.testing.assert_allclose(qvel[:3], est.key_vel[30, KEY_JOINTS.index(0)])
    np.testing.assert_allclose(qpos[hum.QPOS_HINGE_ADR], ref.targets[30])


def test_reference_validates_its_arrays(standing: Reference) -> None:
    kw = {k: getattr(standing, k) for k in ("fps", "height_m", "mass_kg", "joint_rel",
                                            "global_quat", "local_quat", "key_vel", "sensors",
                                            "insole_grf", "insole_cop", "insole_contact")}
    with pytest.raises(ValueError, match="key_vel"):
        Reference(**{**kw, "key_vel": kw["key_vel"][:, :5]})
    bad = kw["sensors"].copy()
    bad[3, 7] = np.nan
    with pytest.raises(ValueError, match="sensors"):
        Reference(**{**kw, "sensors": bad})
    with pytest.raises(ValueError, match="truth"):
        Reference(**kw, truth=Truth(np.zeros((5, 3)), rot.identity_quat((5, 24)),
                                    np.zeros((5, 24, 3)), np.zeros((5, 2))))
    no_truth = Reference(**kw)
    with pytest.raises(ValueError, match="no truth"):
        no_truth.truth_frame(0)
    assert standing.sensors.shape == (121, 57) and standing.sensors.dtype == np.float32


# ---------------------------------------------------------------------------------------------
# Terrain and height map
# ---------------------------------------------------------------------------------------------


def _ray_height(model: mujoco.MjModel, data: mujoco.MjData, xy: np.ndarray) -> float:
    geom = np.zeros(1, np.int32)
    dist = mujoco.mj_ray(model, data, np.array([xy[0], xy[1], 5.0]), np.array([0.0, 0.0, -1.0]),
                         None, 1, -1, geom)
    assert geom[0] == model.geom(hum.FLOOR_GEOM).id
    return 5.0 - dist


def test_height_map_is_zero_on_flat_ground(env, standing: Reference) -> None:
    hm = height_map(Terrain.flat(), np.array([3.0, -2.0]), 1.2)
    assert hm.shape == (MAP_SIZE, MAP_SIZE) and np.all(hm == 0.0)
    assert np.all(Terrain(np.zeros((5, 5)), (2.0, 2.0)).height_at(np.ones((7, 2))) == 0.0)
    env.reset(standing, 0)
    assert np.all(env.observation(standing, 1)[denv.OBS_SLICES["height_map"]] == 0.0)


def test_height_map_matches_mj_ray_on_a_sloped_hfield() -> None:
    slope = Terrain.slope(0.12, -0.05, half_extent=4.0, resolution_m=0.25, offset_m=0.03)
    e = denv.HumanoidEnv(HEIGHT, MASS, terrain=slope)
    m, d = e.model, e.data
    assert m.geom_type[m.geom(hum.FLOOR_GEOM).id] == mujoco.mjtGeom.mjGEOM_HFIELD
    xy, yaw = np.array([0.7, -0.4]), 0.9
    hm = height_map(slope, xy, yaw)
    pts = map_points(xy, yaw)
    np.testing.assert_allclose(hm, 0.03 + 0.12 * pts[..., 0] - 0.05 * pts[..., 1], atol=1e-12)
    for i, j in ((0, 0), (12, 12), (24, 3), (7, 19)):
        assert hm[i, j] == pytest.approx(_ray_height(m, d, pts[i, j]), abs=1e-5)
    # Entry [i, j] is u_i ahead and v_j to the left in the heading frame.
    fwd = np.array([np.cos(yaw), np.sin(yaw)])
    np.testing.assert_allclose(pts[24, 12], xy + 0.75 * fwd, atol=1e-12)
    np.testing.assert_allclose(pts[12, 24], xy + 0.75 * np.array([-fwd[1], fwd[0]]), atol=1e-12)
    # A bumpy grid agrees with MuJoCo's surface on its nodes (row = y, column = x).
    rng = np.random.default_rng(4)
    grid = rng.uniform(-0.1, 0.2, size=(9, 13))
    bumpy = Terrain(grid, (3.0, 2.0), center=(0.5, -0.25))
    b = denv.HumanoidEnv(HEIGHT, MASS, terrain=bumpy)
    for iy, ix in ((1, 1), (4, 6), (7, 11), (2, 9)):
        node = np.array([0.5 - 3.0 + 6.0 * ix / 12, -0.25 - 2.0 + 4.0 * iy / 8])
        assert bumpy.height_at(node) == pytest.approx(grid[iy, ix], abs=1e-12)
        assert _ray_height(b.model, b.data, node) == pytest.approx(grid[iy, ix], abs=1e-5)


def test_humanoid_stands_on_an_hfield_and_terrain_errors() -> None:
    ground = Terrain(np.full((11, 11), 0.2), (5.0, 5.0))
    e = denv.HumanoidEnv(HEIGHT, MASS, terrain=ground)
    q = hum.rest_qpos(HEIGHT)
    q[2] += 0.2
    e.reset(None, qpos=q)
    for _ in range(30):
        res = e.step(np.zeros(hum.NU))
    s = res.state
    assert not res.unstable and np.all(s.foot_contact == 1.0)
    assert s.foot_force[:, 2].sum() == pytest.approx(MASS * 9.81, rel=0.05)
    assert s.root_height == pytest.approx(q[2] - 0.2, abs=0.02)
    with pytest.raises(ValueError, match="heights"):
        Terrain(np.zeros(5))
    with pytest.raises(ValueError, match="NaN"):
        Terrain(np.full((3, 3), np.nan))
    with pytest.raises(ValueError, match="half_extent"):
        Terrain(np.zeros((3, 3)), (0.0, 1.0))
    with pytest.raises(ValueError, match="floor=False"):
        ground.add_to_mjcf(hum.build_mjcf(HEIGHT, MASS))


# ---------------------------------------------------------------------------------------------
# State difference
# ---------------------------------------------------------------------------------------------


def test_fast_rotation_helpers_agree_with_the_rotation_module() -> None:
    rng = np.random.default_rng(0)
    q = rot.quat_normalize(rng.normal(size=(7, 4)))
    m = rot.quat_to_matrix(q)
    np.testing.assert_array_equal(sixd(m), rot.matrix_to_6d(m))
    for i in range(7):
        assert yaw_of(m[i]) == pytest.approx(float(rot.heading_angle(q[i])), abs=1e-12)
    np.testing.assert_allclose(heading_matrix(0.8), rot.quat_to_matrix(rot.quat_about_z(
        np.float64(0.8))), atol=1e-15)


def test_state_difference_is_zero_when_sim_equals_estimate(env) -> None:
    rng = np.random.default_rng(1)
    for _ in range(3):
        qpos, qvel = _random_state(rng)
        sim = env.reset(None, qpos=qpos, qvel=qvel)
        est = _est_from_mujoco(env)
        D = state_difference(sim, est)
        assert D.shape == (DIFF_DIM,) == (222,)
        for name in ("rot_diff", "ang_vel_diff", "key_vel_diff", "pos_diff"):
            assert np.abs(D[DIFF_SLICES[name]]).max() <= 1e-9, name
        H = heading_matrix(float(rot.heading_angle(qpos[3:7])))
        rel = (sim.body_pos - sim.body_pos[0]) @ H
        np.testing.assert_allclose(D[DIFF_SLICES["est_rel_pos"]], rel.ravel(), atol=1e-9)
        est_rot = rot.matrix_to_6d(H.T @ rot.quat_to_matrix(est.sensor_quat))
        np.testing.assert_allclose(D[DIFF_SLICES["est_sensor_rot"]], est_rot.ravel(), atol=1e-9)


def test_state_difference_signs_for_known_offsets(env) -> None:
    rng = np.random.default_rng(2)
    qpos, qvel = _random_state(rng)
    sim = env.reset(None, qpos=qpos, qvel=qvel)
    est = _est_from_mujoco(env)
    yaw = sim.heading
    Hm = heading_matrix(yaw)
    rel = est.joint_rel.copy()
    rel[20] += [0.1, 0.0, 0.0]  # the estimated left wrist 10 cm further along world +x
    seg_q = est.sensor_quat.copy()
    seg_q[0] = rot.quat_mul(rot.quat_about_z(np.float64(0.3)), seg_q[0])  # left forearm +0.3 yaw
    ang = est.sensor_ang_vel.copy()
    ang[1] += [0.0, 0.0, 1.0]  # right forearm spins 1 rad/s faster about +z
    kv = est.key_vel.copy()
    kv[KEY_JOINTS.index(0)] += [0.0, 0.0, 0.5]  # the root rises 0.5 m/s faster
    D = state_difference(sim, EstFrame(rel, seg_q, ang, kv))
    pos = D[DIFF_SLICES["pos_diff"]].reshape(24, 3)
    np.testing.assert_allclose(pos[20], Hm.T @ [0.1, 0.0, 0.0], atol=1e-9)
    pos[20] = 0.0
    assert np.abs(pos).max() <= 1e-9
    rd = D[DIFF_SLICES["rot_diff"]].reshape(4, 6)
    want = rot.matrix_to_6d(rot.quat_to_matrix(rot.quat_about_z(np.float64(0.3)))) - [1, 0, 0,
                                                                                      0, 1, 0]
    np.testing.assert_allclose(rd[0], want, atol=1e-9)
    assert rd[0, 1] == pytest.approx(np.sin(0.3)) and np.abs(rd[1:]).max() <= 1e-9
    av = D[DIFF_SLICES["ang_vel_diff"]].reshape(4, 3)
    np.testing.assert_allclose(av[1], [0.0, 0.0, 1.0], atol=1e-9)
    kd = D[DIFF_SLICES["key_vel_diff"]].reshape(6, 3)
    np.testing.assert_allclose(kd[KEY_JOINTS.index(0)], [0.0, 0.0, 0.5], atol=1e-9)
    # A world +x offset seen from a humanoid facing +y is to its right (heading −y).
    q = qpos.copy()
    q[3:7] = rot.quat_about_z(np.float64(np.pi / 2))
    sim2 = env.reset(None, qpos=q, qvel=np.zeros(hum.NV))
    est2 = _est_from_mujoco(env)
    rel2 = est2.joint_rel.copy()
    rel2[15] += [0.1, 0.0, 0.0]
    D2 = state_difference(sim2, EstFrame(rel2, est2.sensor_quat, est2.sensor_ang_vel,
                                         est2.key_vel))
    np.testing.assert_allclose(D2[DIFF_SLICES["pos_diff"]].reshape(24, 3)[15], [0.0, -0.1, 0.0],
                               atol=1e-9)


def test_state_difference_is_invariant_to_yaw_and_translation(env) -> None:
    rng = np.random.default_rng(3)
    qpos, qvel = _random_state(rng)
    sim = env.reset(None, qpos=qpos, qvel=qvel)
    est = _est_from_mujoco(env)
    est = EstFrame(est.joint_rel + rng.normal(0, 0.05, (24, 3)),
                   rot.quat_normalize(est.sensor_quat + rng.normal(0, 0.1, (4, 4))),
                   est.sensor_ang_vel + rng.normal(0, 0.5, (4, 3)),
                   est.key_vel + rng.normal(0, 0.5, (6, 3)))
    D = state_difference(sim, est)
    assert np.abs(D[DIFF_SLICES["pos_diff"]]).max() > 0.01
    for yaw, shift in ((1.3, np.array([2.0, -3.0, 0.1])), (-2.7, np.array([-0.5, 4.0, 0.0]))):
        qp, qv = _rotate_state(qpos, qvel, yaw, shift)
        sim2 = env.reset(None, qpos=qp, qvel=qv)
        D2 = state_difference(sim2, _rotate_est(est, yaw))
        np.testing.assert_allclose(D2, D, atol=1e-9)


# ---------------------------------------------------------------------------------------------
# Physics environment
# ---------------------------------------------------------------------------------------------


def _rollout(e: denv.HumanoidEnv, ref: Reference, steps: int, start: int = 0) -> np.ndarray:
    e.reset(ref, start)
    rng = np.random.default_rng(9)
    out = []
    for t in range(start + 1, start + 1 + steps):
        res = e.step(ref.targets[t] + rng.normal(0.0, 0.05, hum.NU))
        out.append(np.concatenate([e.data.qpos, e.data.qvel, res.state.torque,
                                   res.state.foot_force.ravel()]))
    return np.array(out)


def test_determinism_bitwise(env, moving: Reference) -> None:
    a = _rollout(env, moving, 40)
    b = _rollout(env, moving, 40)  # the same env, reset again
    c = _rollout(denv.HumanoidEnv(HEIGHT, MASS), moving, 40)  # a fresh env
    assert np.array_equal(a, b) and np.array_equal(a, c)
    assert env.model.opt.integrator == mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    assert env.model.opt.timestep == pytest.approx(1 / 240) and env.substeps == 4
    assert np.abs(np.diff(a[:, :hum.NQ], axis=0)).max() > 1e-3  # it really moved


def test_no_external_or_residual_forces(env, moving: Reference) -> None:
    env.reset(moving, 0)
    for t in range(1, moving.num_frames):
        env.step(moving.targets[t])
        assert not env.data.xfrc_applied.any() and not env.data.qfrc_applied.any()
    assert np.abs(env.sim_state().torque).max() > 1.0


def test_pd_torques_are_clipped_at_the_force_limits(standing: Reference) -> None:
    e = denv.HumanoidEnv(HEIGHT, MASS, physics_hz=240, control_hz=240)  # torque of one substep
    e.reset(None, qpos=standing.truth_qpos[0])
    targets = standing.targets[0].copy()
    knee = H("left_knee_y")
    targets[knee] = hum.JOINT_RANGE[knee, 1]  # a full knee bend at once
    s = e.step(targets).state
    spec = hum.HumanoidSpec(HEIGHT, MASS)
    limit = e.model.actuator_forcerange[:, 1]  # the spec's limits as written to the MJCF
    np.testing.assert_allclose(limit, spec.torque_limit, rtol=1e-9)
    assert spec.kp[knee] * (targets[knee] - standing.targets[0][knee]) > 3 * limit[knee]
    assert np.all(np.abs(s.torque) <= limit + 1e-9)
    assert s.torque[knee] == pytest.approx(limit[knee], rel=1e-9)
    others = np.delete(np.arange(hum.NU), knee)  # the rest hold their pose: small torques
    assert np.abs(s.torque[others]).max() < limit[others].min()


def test_standing_reference_stays_standing_for_two_seconds(env, standing: Reference) -> None:
    env.reset(standing, 0)
    z0 = env.sim_state().root_pos[2]
    worst = 0.0
    for t in range(1, standing.num_frames):  # 2 s at 60 Hz
        res = env.step(target_angles(standing, t))
        truth = standing.truth_frame(t)
        assert not res.unstable and not drew.has_fallen(res.state, truth.body_pos)
        worst = max(worst, float(np.linalg.norm(res.state.body_pos - truth.body_pos, axis=1)
                                 .max()))
    s = res.state
    assert abs(s.root_pos[2] - z0) < 0.02 and np.linalg.norm(s.root_pos[:2]) < 0.05
    assert worst < 0.05  # every body within 5 cm of the reference throughout
    assert np.all(s.foot_contact == 1.0)
    assert s.foot_force[:, 2].sum() == pytest.approx(MASS * 9.81, rel=0.03)
    assert np.abs(s.qvel).max() < 0.2


def test_sim_state_velocities_and_contact_forces(standing: Reference) -> None:
    e = denv.HumanoidEnv(HEIGHT, MASS, physics_hz=240, control_hz=240)  # one substep
    e.reset(None, qpos=standing.truth_qpos[0], qvel=np.zeros(hum.NV))
    for _ in range(40):
        s = e.step(standing.targets[0]).state
    m, d = e.model, e.data
    # Ground force on each foot = the sum of mj_contactForce over its contacts, world frame.
    feet = [{m.geom(f"{side}_{part}").id for part in ("rearfoot", "forefoot")}
            for side in ("left", "right")]
    force, f6 = np.zeros((2, 3)), np.zeros(6)
    assert d.ncon >= 4
    for i in range(d.ncon):
        c = d.contact[i]
        mujoco.mj_contactForce(m, d, i, f6)
        foot = c.geom2 if c.geom1 == m.geom(hum.FLOOR_GEOM).id else c.geom1
        sign = 1.0 if c.geom2 == foot else -1.0
        force[0 if foot in feet[0] else 1] += sign * (c.frame.reshape(3, 3).T @ f6[:3])
    # (the contacts now in d.contact are the ones the last substep's forces came from)
    np.testing.assert_allclose(s.foot_force, force, atol=1e-6)
    assert np.all(s.foot_force[:, 2] > 100.0) and np.all(s.foot_contact == 1.0)
    # Body velocities against mj_objectVelocity at the body origins.
    q, v = _random_state(np.random.default_rng(5))
    s = e.reset(None, qpos=q, qvel=v)
    est = _est_from_mujoco(e)
    np.testing.assert_allclose(s.body_lin_vel[list(KEY_JOINTS)], est.key_vel, atol=1e-9)
    np.testing.assert_allclose(s.root_lin_vel, v[:3], atol=1e-12)
    np.testing.assert_allclose(s.root_ang_vel, rot.quat_apply(q[3:7], v[3:6]), atol=1e-9)
    np.testing.assert_array_equal(s.hinge_pos, q[hum.QPOS_HINGE_ADR])
    np.testing.assert_array_equal(s.hinge_vel, v[hum.QVEL_HINGE_ADR])
    assert s.foot_contact.tolist() == [0.0, 0.0]  # 1.5 m up in the air


def test_observation_layout(env, standing: Reference) -> None:
    assert denv.OBS_DIM == 57 + 222 + 225 + 69 + 625 == 1198
    assert sum(n for _, n in denv.OBS_LAYOUT) == denv.OBS_DIM
    env.reset(standing, 10)
    obs = env.observation(standing, 11)
    assert obs.shape == (denv.OBS_DIM,) and obs.dtype == np.float32 and np.isfinite(obs).all()
    s = denv.OBS_SLICES
    np.testing.assert_array_equal(obs[s["sensors"]], standing.sensors[11])
    sim = env.sim_state()
    np.testing.assert_allclose(obs[s["diff"]], state_difference(sim, standing.est_frame(11)),
                               atol=1e-6)
    np.testing.assert_allclose(obs[s["target_diff"]], standing.targets[11] - sim.hinge_pos,
                               atol=1e-6)
    own = obs[s["self"]]
    ss = denv.SELF_SLICES
    assert own[ss["root_height"]][0] == pytest.approx(sim.root_pos[2], abs=1e-6)
    np.testing.assert_allclose(own[ss["hinge_pos"]], sim.hinge_pos, atol=1e-6)
    np.testing.assert_allclose(own[ss["root_rot"]], rot.matrix_to_6d(np.eye(3)), atol=1e-6)
    assert own[ss["foot_contact"]].tolist() == sim.foot_contact.tolist()
    # On a slope the height map is the terrain around the root in its heading frame.
    slope = Terrain.slope(0.1, 0.0, half_extent=3.0, resolution_m=0.2)
    e = denv.HumanoidEnv(HEIGHT, MASS, terrain=slope)
    e.reset(None, qpos=standing.truth_qpos[0])
    hm = e.observation(standing, 1)[s["height_map"]].reshape(MAP_SIZE, MAP_SIZE)
    np.testing.assert_allclose(hm, height_map(slope, np.zeros(2), 0.0), atol=1e-6)
    assert hm[24, 12] == pytest.approx(0.075, abs=1e-6) and hm[0, 12] == pytest.approx(-0.075,
                                                                                     abs=1e-6)


def test_reset_from_estimate_touches_the_ground_and_perturbs_reproducibly(
        env, standing: Reference) -> None:
    no_truth = Reference(**{k: getattr(standing, k) for k in (
        "fps", "height_m", "mass_kg", "joint_rel", "global_quat", "local_quat", "key_vel",
        "sensors", "insole_grf", "insole_cop", "insole_contact")})
    s = env.reset(no_truth, 5)
    assert abs(env.foot_clearance()) < 1e-9
    assert np.linalg.norm(s.root_pos[:2]) < 1e-9
    a = env.reset(standing, 5, angle_noise=0.05, vel_noise=0.2, rng=np.random.default_rng(7))
    b = env.reset(standing, 5, angle_noise=0.05, vel_noise=0.2, rng=np.random.default_rng(7))
    assert np.array_equal(a.qpos, b.qpos) and np.array_equal(a.qvel, b.qvel)
    assert np.abs(a.hinge_pos - standing.targets[5]).max() > 0.01
    assert np.all(a.hinge_pos >= hum.JOINT_RANGE[:, 0])
    assert env.foot_clearance() >= -1e-9
    for dz in (-0.03, 0.2):  # an explicit state on_floor is lowered or lifted onto the floor
        q = standing.truth_qpos[5].copy()
        q[2] += dz
        env.reset(None, qpos=q, on_floor=True)
        assert abs(env.foot_clearance()) < 1e-9
        env.reset(None, qpos=q)
        assert env.foot_clearance() == pytest.approx(dz, abs=0.005)  # as given
    with pytest.raises(ValueError, match="rng"):
        env.reset(standing, 5, angle_noise=0.1)
    with pytest.raises(ValueError, match="Hz"):
        denv.HumanoidEnv(HEIGHT, MASS, control_hz=30).reset(standing, 0)
    with pytest.raises(ValueError, match="multiple"):
        denv.HumanoidEnv(HEIGHT, MASS, physics_hz=250, control_hz=60)


def test_step_rejects_bad_targets(env, standing: Reference) -> None:
    env.reset(standing, 0)
    with pytest.raises(ValueError, match="shape"):
        env.step(np.zeros(68))
    bad = np.zeros(hum.NU)
    bad[3] = np.nan
    with pytest.raises(ValueError, match="NaN"):
        env.step(bad)


# ---------------------------------------------------------------------------------------------
# Rewards and termination
# ---------------------------------------------------------------------------------------------


def test_imitation_errors_reward_power_and_fall(env, moving: Reference) -> None:
    sim = env.reset(None, qpos=moving.truth_qpos[20], qvel=moving.truth_qvel[20])
    same = TruthFrame(sim.body_pos, sim.body_quat, sim.body_lin_vel, sim.body_ang_vel,
                      np.ones(2))
    err = drew.imitation_errors(sim, same)
    assert max(err.pos, err.vel, err.ang_vel) == 0.0 and err.rot < 1e-12
    assert drew.imitation_reward(err) == pytest.approx(1.0)
    rng = np.random.default_rng(6)
    other_q = rot.quat_normalize(rng.normal(size=(24, 4)))
    shifted = TruthFrame(sim.body_pos + [0.1, 0.0, 0.0], other_q, sim.body_lin_vel + 1.0,
                         sim.body_ang_vel, np.ones(2))
    err = drew.imitation_errors(sim, shifted)
    assert err.pos == pytest.approx(0.01 / 3) and err.vel == pytest.approx(1.0)
    assert err.rot == pytest.approx(float(np.mean(rot.quat_geodesic(sim.body_quat, other_q) ** 2)))
    want = (0.5 * np.exp(-100 * 0.01 / 3) + 0.3 * np.exp(-10 * err.rot) + 0.1 * np.exp(-0.1)
            + 0.1)
    assert drew.imitation_reward(err) == pytest.approx(want)
    # the pelvis's horizontal velocity: 1 m/s off in x and in y
    assert err.root_vel == pytest.approx(2.0)
    want_rv = (0.4 * np.exp(-100 * 0.01 / 3) + 0.3 * np.exp(-10 * err.rot) + 0.1 * np.exp(-0.1)
               + 0.1 + 0.1 * np.exp(-10 * 2.0))
    assert drew.imitation_reward(err, drew.ROOT_VEL_WEIGHTS) == pytest.approx(want_rv)
    s = env.step(moving.targets[21]).state
    assert drew.power(s) == pytest.approx(float(np.sum(np.abs(s.torque * s.hinge_vel))))
    assert drew.power(s) > 0.0
    # Termination.
    tf = moving.truth_frame(21)
    assert not drew.has_fallen(s, tf.body_pos)
    assert not drew.has_fallen(s, s.body_pos + [0.0, 0.4, 0.0])
    assert drew.has_fallen(s, s.body_pos + np.where(np.arange(24)[:, None] == 22, 0.6, 0.0))
    # Anchored: a horizontal drift of the whole body is not an error, a raised body is.
    drift = s.body_pos + [0.8, -0.9, 0.0]
    assert drew.has_fallen(s, drift) and not drew.has_fallen(s, drift, anchor_xy=True)
    assert drew.has_fallen(s, s.body_pos + [0.0, 0.0, 0.6], max_distance=0.5, anchor_xy=True)
    moved = TruthFrame(sim.body_pos + [0.8, -0.9, 0.0], sim.body_quat, sim.body_lin_vel,
                       sim.body_ang_vel, np.ones(2))
    assert drew.imitation_errors(sim, moved).pos == pytest.approx((0.64 + 0.81) / 3)
    assert drew.imitation_errors(sim, moved, anchor_xy=True).pos == pytest.approx(0.0, abs=1e-20)
    bent = sim.body_pos + np.where(np.arange(24)[:, None] == 15, [0.3, 0.0, 0.0], 0.0)
    err = drew.imitation_errors(sim, TruthFrame(bent + [2.0, 0.0, 0.0], sim.body_quat,
                                                sim.body_lin_vel, sim.body_ang_vel, np.ones(2)),
                                anchor_xy=True)
    assert err.pos == pytest.approx(0.09 / 72)
    low = env.reset(None, qpos=np.r_[0.0, 0.0, 0.25, 1.0, 0.0, 0.0, 0.0, np.zeros(69)])
    assert low.root_height == pytest.approx(0.25) and drew.has_fallen(low)


# ---------------------------------------------------------------------------------------------
# Training episodes and vectorised environments
# ---------------------------------------------------------------------------------------------


def test_tracking_episode(standing: Reference, moving: Reference) -> None:
    te = dtrack.TrackingEnv([standing], seed=0, config=dtrack.TrackingConfig(episode_frames=12))
    obs = te.reset(frame=3)
    assert obs.shape == (te.obs_dim,) and te.act_dim == hum.NUM_HINGES
    for k in range(12):
        obs, reward, terminated, truncated, info = te.step(np.zeros(te.act_dim))
        assert 0.9 < reward <= 1.0 and not terminated and info["frame"] == 4 + k
        assert truncated == (k == 11)
    feats = dtrack.amp_features({k: np.asarray(v)[None] for k, v in info.items()})
    sim = te.env.sim_state()
    np.testing.assert_array_equal(feats[0], frame_features(**sim.amp_inputs()))
    assert feats.shape == (1, FRAME_DIM) and standing.amp_frames().shape == (121, FRAME_DIM)
    # Large residuals knock it over: the episode terminates on the fall check.
    te.reset(frame=0)
    rng = np.random.default_rng(0)
    for _ in range(110):
        *_, terminated, truncated, info = te.step(rng.choice([-1.0, 1.0], te.act_dim))
        if terminated or truncated:
            break
    assert terminated
    with pytest.raises(ValueError, match="truth"):
        dtrack.TrackingEnv([Reference(**{k: getattr(moving, k) for k in (
            "fps", "height_m", "mass_kg", "joint_rel", "global_quat", "local_quat", "key_vel",
            "sensors", "insole_grf", "insole_cop", "insole_contact")})])


def _failing_factory(index: int) -> dtrack.TrackingEnv:
    raise RuntimeError(f"factory refuses env {index}")


def _count_resets(env: dtrack.TrackingEnv, index: int) -> None:
    """A reset hook that leaves a trace on the environment (env.auto_resets)."""
    env.auto_resets = getattr(env, "auto_resets", 0) + 1
    env.last_hook_index = index


def test_vec_env_matches_single_envs(standing: Reference, moving: Reference) -> None:
    assert split_indices(5, 2) == [[0, 1, 2], [3, 4]]
    cfg = dtrack.TrackingConfig(episode_frames=7, angle_noise=0.02, vel_noise=0.05)
    factory = functools.partial(dtrack.make_tracking_env, refs=[standing, moving], seed=11,
                                config=cfg)
    n, steps = 4, 16
    rng = np.random.default_rng(1)
    actions = rng.normal(0.0, 0.1, (steps, n, hum.NUM_HINGES))
    singles = [factory(i) for i in range(n)]
    want_obs0 = np.stack([e.reset() for e in singles])
    want = []
    for k in range(steps):
        rows = []
        for i, e in enumerate(singles):
            o, r, te, tr, _ = e.step(actions[k, i])
            final = o
            if te or tr:
                o = e.reset()
            rows.append((o, r, te, tr, final))
        want.append([np.stack(c) for c in zip(*rows, strict=True)])
    with VecEnv(factory, n, num_workers=2, reset_hook=_count_resets) as venv:
        np.testing.assert_array_equal(venv.reset(), want_obs0)
        ended = np.zeros(n, dtype=int)
        for k in range(steps):
            got = venv.step(actions[k])
            for g, w in zip((got.obs, got.reward, got.terminated, got.truncated, got.final_obs),
                            want[k], strict=True):
                np.testing.assert_array_equal(g, w)
            ended += got.done
            assert got.info["amp_body_pos"].shape == (n, 24, 3)
            assert got.obs.dtype == np.float32 and got.obs.shape == (n, denv.OBS_DIM)
        assert np.all(ended >= 1)  # every env auto-reset at least once (7-frame episodes)
        assert venv.get_attr("ref_index") == [e.ref_index for e in singles]
        assert venv.get_attr("auto_resets") == ended.tolist()
        assert venv.get_attr("last_hook_index") == list(range(n))
        with pytest.raises(RuntimeError, match="action has shape"):
            venv.step(np.zeros((n, 5)))
    with pytest.raises(RuntimeError, match="factory refuses env"):
        VecEnv(_failing_factory, 2, num_workers=1)


@pytest.mark.slow
def test_control_step_rate() -> None:
    """Throughput per core, printed (a measurement, not a gate: the cores are shared)."""
    rate = dtrack.step_rate(600)
    print(f"\ncontrol steps/s per core: step {rate['step_per_s']:.0f}, tracking step "
          f"(+ observation, reward, termination) {rate['tracking_step_per_s']:.0f}")
    assert set(rate) == {"step_per_s", "tracking_step_per_s"}
    assert all(np.isfinite(v) and v > 0 for v in rate.values())


def test_a_loaded_foot_rests_on_the_floor_not_in_it(env, standing: Reference) -> None:
    """Standing for a second, both sole sites rest within 1 mm of the floor; with MuJoCo's
    default contact (no margin, solref 0.02 s) they sink deeper."""

    def sole_heights(e: denv.HumanoidEnv) -> np.ndarray:
        e.reset(standing, 0)
        for t in range(1, 61):
            e.step(standing.targets[t])
        sites = [e.model.site(n).id for n in hum.SOLE_SITES]
        return e.data.site_xpos[sites, 2]

    assert np.abs(sole_heights(env)).max() < 0.001
    soft = denv.HumanoidEnv(HEIGHT, MASS)
    soft.model.geom_margin[:] = 0.0
    soft.model.geom_solref[:] = [0.02, 1.0]
    assert sole_heights(soft).max() < -0.0006
