"""The MuJoCo humanoid: structure, FK agreement with the skeleton, mass, PD, standing, CLI."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest
from typer.testing import CliRunner

from services.body import anthropometry as anthro
from services.body import humanoid as hum
from services.body import rotations as rot
from services.body.skeleton import JOINT_NAMES, NUM_JOINTS, PARENTS, Skeleton, sole_points
from services.cli import app

SUBJECTS = [(1.55, 50.0), (1.90, 100.0)]


@pytest.fixture(scope="module")
def model() -> mujoco.MjModel:
    return hum.load_model(1.75, 70.0)


def _same_rotation(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Largest quaternion difference up to sign, per row."""
    return np.minimum(np.abs(a - b).max(-1), np.abs(a + b).max(-1))


def _pose(model: mujoco.MjModel, angles_deg: dict[str, float]) -> np.ndarray:
    """Global joint positions (24, 3), SMPL order, for the rest pose plus some hinge angles."""
    data = mujoco.MjData(model)
    for name, deg in angles_deg.items():
        k = hum.HINGE_NAMES.index(name)
        lo, hi = hum.JOINT_RANGE_DEG[k]
        assert lo <= deg <= hi, f"{name}={deg} is outside its range [{lo}, {hi}]"
        data.qpos[hum.QPOS_HINGE_ADR[k]] = np.deg2rad(deg)
    mujoco.mj_kinematics(model, data)
    return data.xpos[hum.BODY_ID].copy()


def test_model_dimensions_and_layout(model: mujoco.MjModel) -> None:
    assert (model.nbody, model.nu, model.njnt, model.nq, model.nv) == (25, 69, 70, hum.NQ, hum.NV)
    assert model.jnt_type[0] == mujoco.mjtJoint.mjJNT_FREE
    for j, name in enumerate(JOINT_NAMES):
        b = model.body(name).id
        assert b == hum.BODY_ID[j]
        assert model.body_parentid[b] == (0 if j == 0 else hum.BODY_ID[PARENTS[j]])
        assert np.all(model.body_quat[b] == [1.0, 0.0, 0.0, 0.0])
    for k, name in enumerate(hum.HINGE_NAMES):
        jid = model.joint(name).id
        assert model.jnt_qposadr[jid] == hum.QPOS_HINGE_ADR[k]
        assert model.jnt_dofadr[jid] == hum.QVEL_HINGE_ADR[k]
        np.testing.assert_array_equal(model.jnt_axis[jid], np.eye(3)[k % 3])
        assert model.actuator_trnid[k, 0] == jid
        assert model.actuator(k).name == name
    assert sorted(hum.QPOS_HINGE_ADR) == list(range(7, 76))


def test_fk_matches_skeleton_for_random_poses(model: mujoco.MjModel) -> None:
    rng = np.random.default_rng(0)
    skel = Skeleton(1.75)
    data = mujoco.MjData(model)
    lo, hi = hum.JOINT_RANGE[:, 0], hum.JOINT_RANGE[:, 1]
    for _ in range(25):
        angles = rng.uniform(lo, hi)
        root_q = rot.quat_normalize(rng.normal(size=4))
        root_p = rng.uniform(-2.0, 2.0, size=3)
        data.qpos[:3], data.qpos[3:7] = root_p, root_q
        data.qpos[hum.QPOS_HINGE_ADR] = angles
        mujoco.mj_kinematics(model, data)
        local = np.concatenate([root_q[None], rot.euler_xyz_to_quat(angles.reshape(23, 3))])
        pos, quat = skel.fk(local, root_p)
        assert np.abs(data.xpos[hum.BODY_ID] - pos).max() <= 1e-6
        assert _same_rotation(data.xquat[hum.BODY_ID], quat).max() <= 1e-6


def test_pose_qpos_round_trip_prefers_in_limit_angles() -> None:
    rng = np.random.default_rng(1)
    angles = rng.uniform(hum.JOINT_RANGE[:, 0], hum.JOINT_RANGE[:, 1], size=(10, hum.NUM_HINGES))
    local = np.concatenate([rot.quat_normalize(rng.normal(size=(10, 1, 4))),
                            rot.euler_xyz_to_quat(angles.reshape(10, 23, 3))], axis=1)
    root = rng.normal(size=(10, 3))
    qpos = hum.pose_to_qpos(local, root)
    back, root_back = hum.qpos_to_pose(qpos)
    assert _same_rotation(back.reshape(-1, 4), local.reshape(-1, 4)).max() < 1e-9
    np.testing.assert_allclose(root_back, root)
    # Hip flexion of 110° is beyond the principal XYZ branch (|b| <= 90°).
    hip = hum.HINGE_NAMES.index("left_hip_y")
    flexed = np.zeros(hum.NUM_HINGES)
    flexed[hip] = np.deg2rad(-110.0)
    local = np.concatenate([rot.identity_quat((1,)), rot.euler_xyz_to_quat(flexed.reshape(23, 3))])
    got = hum.pose_to_qpos(local, np.zeros(3))[hum.QPOS_HINGE_ADR]
    np.testing.assert_allclose(got, flexed, atol=1e-9)
    with pytest.raises(ValueError, match="local_quat"):
        hum.pose_to_qpos(np.zeros((23, 4)), np.zeros(3))
    with pytest.raises(ValueError, match="qpos"):
        hum.qpos_to_pose(np.zeros(75))


@pytest.mark.parametrize(("height", "mass"), SUBJECTS)
def test_mass_and_inertia(height: float, mass: float) -> None:
    m = hum.load_model(height, mass)
    skel = Skeleton(height)
    assert m.body_mass.sum() == pytest.approx(mass, rel=1e-9)
    np.testing.assert_allclose(m.body_mass[hum.BODY_ID], anthro.segment_masses(mass), rtol=1e-9)
    np.testing.assert_allclose(m.body_ipos[hum.BODY_ID], anthro.com_local(skel), atol=1e-9)
    assert np.all(m.body_mass[1:] > 0) and np.all(m.body_inertia[1:] > 0)
    inertia = np.sort(m.body_inertia[1:], axis=1)  # principal moments obey the triangle rule
    assert np.all(inertia[:, 0] + inertia[:, 1] >= inertia[:, 2] * (1 - 1e-9))


def test_pd_gains_ranges_and_torque_limits() -> None:
    height, mass = 1.90, 100.0
    m = hum.load_model(height, mass)
    scale = (mass / 70.0) * (height / 1.70)
    kp = m.actuator_gainprm[:, 0]
    np.testing.assert_allclose(m.actuator_biasprm[:, 1], -kp)
    expected = {"left_knee_y": (800, 80, 500), "right_foot_x": (500, 50, 200),
                "spine2_z": (1000, 100, 500), "left_shoulder_x": (500, 50, 250),
                "head_y": (500, 50, 150), "right_wrist_z": (300, 30, 150)}
    for name, (p, d, lim) in expected.items():
        a = m.actuator(name).id
        assert kp[a] == pytest.approx(p * scale)
        assert -m.actuator_biasprm[a, 2] == pytest.approx(d * scale)
        np.testing.assert_allclose(m.actuator_forcerange[a], [-lim * scale, lim * scale])
    assert np.all(m.actuator_forcelimited) and np.all(m.actuator_ctrllimited)
    hinge_ids = [m.joint(n).id for n in hum.HINGE_NAMES]
    np.testing.assert_allclose(m.jnt_range[hinge_ids], hum.JOINT_RANGE)
    np.testing.assert_allclose(m.actuator_ctrlrange, hum.JOINT_RANGE)
    assert np.all(m.jnt_limited[hinge_ids])
    assert np.all((hum.JOINT_RANGE[:, 0] < 0) & (hum.JOINT_RANGE[:, 1] > 0))  # rest pose inside
    assert np.all(m.dof_armature[6:] > 0) and np.all(m.dof_damping[6:] > 0)
    assert m.opt.integrator == mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    np.testing.assert_allclose(m.opt.gravity, [0, 0, -9.81])


def test_right_limits_mirror_left() -> None:
    for k, name in enumerate(hum.HINGE_NAMES):
        if not name.startswith("right_"):
            continue
        lo, hi = hum.JOINT_RANGE_DEG[hum.HINGE_NAMES.index("left_" + name[6:])]
        want = (lo, hi) if name.endswith("_y") else (-hi, -lo)
        np.testing.assert_array_equal(hum.JOINT_RANGE_DEG[k], want)


def test_joint_limit_signs_are_anatomical(model: mujoco.MjModel) -> None:
    J = {n: i for i, n in enumerate(JOINT_NAMES)}
    rest = _pose(model, {})
    # Arms down at the sides.
    p = _pose(model, {"left_shoulder_x": -90, "right_shoulder_x": 90})
    for side in ("left", "right"):
        sh, wr = p[J[f"{side}_shoulder"]], p[J[f"{side}_wrist"]]
        arm = np.linalg.norm(rest[J[f"{side}_wrist"]] - rest[J[f"{side}_shoulder"]])
        assert wr[2] < sh[2] - 0.95 * arm and abs(wr[1] - sh[1]) < 0.05
    # Elbow flexion brings the forearm forward.
    p = _pose(model, {"left_elbow_z": -90, "right_elbow_z": 90})
    for side in ("left", "right"):
        assert p[J[f"{side}_wrist"], 0] > p[J[f"{side}_elbow"], 0] + 0.2
    # Hip flexion brings the knee forward; knee flexion takes the shank back.
    p = _pose(model, {"left_hip_y": -90, "right_hip_y": -90})
    q = _pose(model, {"left_knee_y": 90, "right_knee_y": 90})
    for side in ("left", "right"):
        assert p[J[f"{side}_knee"], 0] > p[J[f"{side}_hip"], 0] + 0.3
        assert q[J[f"{side}_ankle"], 0] < q[J[f"{side}_knee"], 0] - 0.3
    # Hip abduction moves each knee outward.
    p = _pose(model, {"left_hip_x": 30, "right_hip_x": -30})
    assert p[J["left_knee"], 1] > rest[J["left_knee"], 1] + 0.1
    assert p[J["right_knee"], 1] < rest[J["right_knee"], 1] - 0.1
    # Plantarflexion lowers the toes; trunk flexion moves the neck forward.
    p = _pose(model, {"left_ankle_y": 40, "spine1_y": 30})
    assert p[J["left_foot"], 2] < rest[J["left_foot"], 2] - 0.05
    assert p[J["neck"], 0] > rest[J["neck"], 0] + 0.1


def _box_bottom(data: mujoco.MjData, model: mujoco.MjModel, g: int) -> float:
    r = data.geom_xmat[g].reshape(3, 3)
    return float(data.geom_xpos[g, 2] - np.abs(r[2]) @ model.geom_size[g])


@pytest.mark.parametrize(("height", "mass"), SUBJECTS)
def test_soles_on_the_floor_in_rest_pose(height: float, mass: float) -> None:
    m = hum.load_model(height, mass)
    d = mujoco.MjData(m)
    np.testing.assert_allclose(d.qpos, hum.rest_qpos(height))  # qpos0 is the standing rest pose
    mujoco.mj_kinematics(m, d)
    for name in hum.FOOT_GEOMS:
        g = m.geom(name).id
        assert m.geom_type[g] == mujoco.mjtGeom.mjGEOM_BOX
        assert abs(_box_bottom(d, m, g)) < 1e-9
    skel = Skeleton(height)
    for side, ankle in (("left", 7), ("right", 8)):
        for site in ("sole", "heel", "toe"):
            assert abs(d.site(f"{side}_{site}").xpos[2]) < 1e-9
        np.testing.assert_allclose(d.site(f"{side}_sole").xpos[:2], skel.rest_positions[ankle, :2])
    for side, tag in enumerate(("left", "right")):  # sites are the skeleton's sole points
        pts = sole_points(skel, side)
        np.testing.assert_allclose(m.site(f"{tag}_heel").pos, pts["heel"], atol=1e-9)
        np.testing.assert_allclose(m.site(f"{tag}_toe").pos, pts["toe"], atol=1e-9)
    heel, toe = d.site("left_heel").xpos, d.site("left_toe").xpos
    assert 0.2 * height > toe[0] - heel[0] > 0.12 * height  # a foot about 15 % of height


def test_only_feet_touch_the_floor(model: mujoco.MjModel) -> None:
    def collides(m: mujoco.MjModel, a: int, b: int) -> bool:
        return bool((m.geom_contype[a] & m.geom_conaffinity[b])
                    or (m.geom_contype[b] & m.geom_conaffinity[a]))

    for hands, extra in ((False, set()), (True, {"left_wrist", "right_wrist", "left_hand",
                                                  "right_hand"})):
        m = model if not hands else hum.load_model(1.75, 70.0, hand_contacts=True)
        floor = m.geom(hum.FLOOR_GEOM).id
        assert m.geom_type[floor] == mujoco.mjtGeom.mjGEOM_PLANE
        assert m.geom_friction[floor, 0] == pytest.approx(1.0)
        touching = {m.geom(g).name for g in range(m.ngeom) if g != floor and collides(m, g, floor)}
        assert touching == set(hum.FOOT_GEOMS) | extra
        body_geoms = [g for g in range(m.ngeom) if g != floor]
        assert not any(collides(m, a, b) for a in body_geoms for b in body_geoms)
    bare = hum.load_model(1.75, 70.0, floor=False, timestep=1 / 240)
    assert bare.opt.timestep == pytest.approx(1 / 240)
    assert mujoco.mjtGeom.mjGEOM_PLANE not in set(bare.geom_type)


@pytest.mark.parametrize(("height", "mass"), SUBJECTS)
def test_stands_for_five_seconds_on_its_pd(height: float, mass: float) -> None:
    m = hum.load_model(height, mass)
    d = mujoco.MjData(m)
    d.qpos[:] = hum.rest_qpos(height)
    d.ctrl[:] = 0.0
    z0 = d.qpos[2]
    steps = round(5.0 / m.opt.timestep)
    drift, depth = 0.0, 0.0
    for _ in range(steps):
        mujoco.mj_step(m, d)
        drift = max(drift, abs(d.qpos[2] - z0))
        if d.ncon:
            depth = max(depth, -float(d.contact.dist[: d.ncon].min()))
    assert drift < 0.05
    assert depth < 0.005
    assert np.linalg.norm(d.qpos[:2]) < 0.05 and np.abs(d.qvel).max() < 0.05
    feet = {m.geom(hum.FOOT_GEOMS[i]).id for i in range(4)}
    touching = {int(g) for c in d.contact[: d.ncon] for g in (c.geom1, c.geom2)}
    assert feet <= touching


def test_rejects_implausible_subjects() -> None:
    for kwargs, field in (({"height_m": 0.2, "mass_kg": 70}, "height_m"),
                          ({"height_m": 1.7, "mass_kg": -5}, "mass_kg"),
                          ({"height_m": float("nan"), "mass_kg": 70}, "height_m"),
                          ({"height_m": 1.7, "mass_kg": 70, "timestep": 0.0}, "timestep")):
        with pytest.raises(ValueError, match=field):
            hum.build_mjcf(**kwargs)


def test_build_is_deterministic() -> None:
    assert hum.build_mjcf(1.62, 58.0) == hum.build_mjcf(1.62, 58.0)
    assert hum.build_mjcf(1.62, 58.0) != hum.build_mjcf(1.63, 58.0)
    assert NUM_JOINTS == len(hum.BODY_ORDER) == 24


def test_cli_writes_a_loadable_model(tmp_path) -> None:
    out = tmp_path / "sub" / "humanoid.xml"
    result = CliRunner().invoke(app, ["humanoid", "--height", "1.75", "--mass", "70",
                                      "--out", str(out)])
    assert result.exit_code == 0, result.output
    m = mujoco.MjModel.from_xml_path(str(out))
    assert m.nu == 69 and m.body_mass.sum() == pytest.approx(70.0)
