"""The whole-body inverse-dynamics QP base (dynamics/wbc.py) and its contact plan."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from services.body import humanoid as hum
from services.dynamics import wbc as wbc_mod
from services.dynamics import wbc_qp
from services.dynamics.contact_plan import build_plan
from services.dynamics.env import HumanoidEnv
from services.dynamics.reference import Reference, standing_reference
from services.dynamics.wbc import WholeBodyController
from services.motion.clip import Motion


def _standing(seconds: float = 1.5):
    ref = standing_reference(seconds=seconds)
    env = HumanoidEnv(ref.height_m, ref.mass_kg, actuation="motor", rigid_sole=True)
    env.reset(ref, 0)
    ctrl = WholeBodyController(env.model, env.data, env.spec,
                               control_dt=env.control_dt)
    return ref, build_plan(ref), env, ctrl


def test_actuators_drive_the_dofs_the_qp_plans_for():
    _, _, env, ctrl = _standing(0.5)
    m = env.model
    assert np.array_equal(ctrl.dof, hum.QVEL_HINGE_ADR)
    for k, name in enumerate(hum.HINGE_NAMES):
        assert m.joint(int(m.actuator_trnid[k, 0])).name == name


def test_no_root_actuation_and_no_external_force_while_the_qp_runs():
    ref, plan, env, ctrl = _standing(1.0)
    m, d = env.model, env.data
    M = np.zeros((hum.NV, hum.NV))
    for t in range(1, plan.num_frames):
        env.step_wbc(lambda t=t: ctrl.command(plan, t))
        assert np.all(d.qfrc_actuator[:6] == 0.0)
        assert not d.qfrc_applied.any() and not d.xfrc_applied.any()
        # the pelvis moves by gravity and the contact forces alone: the root rows of
        # M q̈ + bias − passive − constraint (MuJoCo's contacts and limits) are zero
        mujoco.mj_fullM(m, d, M)
        root = (M @ d.qacc + d.qfrc_bias - d.qfrc_passive - d.qfrc_constraint)[:6]
        assert np.abs(root).max() < 1e-6 * ref.mass_kg * 9.81
    assert env.sim_state().root_height > 0.9
    assert ctrl.stats.fallbacks == 0


def test_the_qp_contact_wrench_equals_mujocos_on_a_standing_humanoid():
    ref, plan, env, ctrl = _standing(1.0)
    m, d = env.model, env.data
    f6 = np.zeros(6)
    for t in range(1, 31):
        mujoco.mj_step1(m, d)
        tau = ctrl.command(plan, t)
        d.ctrl[:] = tau
        mujoco.mj_step2(m, d)
        total = np.zeros(3)
        for i in range(d.ncon):
            mujoco.mj_contactForce(m, d, i, f6)
            total += d.contact[i].frame.reshape(3, 3).T @ f6[:3]  # floor is geom1: on the foot
        for _ in range(env.substeps - 1):
            mujoco.mj_step(m, d)
    planned = ctrl.last_forces.sum(axis=0)
    weight = ref.mass_kg * 9.81
    assert planned[2] == pytest.approx(weight, rel=0.02)
    assert np.abs(total - planned).max() < 0.01 * weight


def test_stance_feet_do_not_slip_under_a_push():
    ref, plan, env, ctrl = _standing(1.5)
    q, v = env.data.qpos.copy(), env.data.qvel.copy()
    v[0:2] += [0.25, 0.15]  # a shove of the whole body (m/s), no external force
    env.reset(None, qpos=q, qvel=v)
    feet = [ctrl.feet[0], ctrl.feet[1]]
    start = env.data.xpos[feet].copy()
    for t in range(1, plan.num_frames):
        env.step_wbc(lambda t=t: ctrl.command(plan, t))
    moved = np.linalg.norm(env.data.xpos[feet] - start, axis=1)
    assert moved.max() < 0.01, moved  # a slipping foot would travel tens of cm
    assert env.sim_state().root_height > 0.9


def test_a_failed_solve_falls_back_to_pd_and_is_counted(monkeypatch):
    ref, plan, env, ctrl = _standing(0.5)
    monkeypatch.setattr(wbc_qp.daqp, "solve",
                        lambda *a, **k: (np.full(a[0].shape[0], np.nan), 0.0, -1, {}))
    res = env.step_wbc(lambda: ctrl.command(plan, 1))
    assert ctrl.stats.solves == 1 and ctrl.stats.fallbacks == 1
    assert ctrl.stats.fallbacks_per_1000 == 1000.0
    assert np.isfinite(res.state.torque).all()


def test_the_qp_base_is_deterministic():
    def run() -> np.ndarray:
        _, plan, env, ctrl = _standing(0.5)
        for t in range(1, plan.num_frames):
            env.step_wbc(lambda t=t: ctrl.command(plan, t))
        return env.data.qpos.copy()

    assert np.array_equal(run(), run())


def _walk_reference() -> Reference:
    from services.motion.procedural import generate_motion

    motion: Motion = generate_motion(5, 4.0)
    return Reference.from_motion(motion, name="walk")


def test_the_plan_pins_stance_feet_and_keeps_swings_above_the_floor():
    ref = _walk_reference()
    plan = build_plan(ref)
    from services.motion.soles import contact_runs

    pinned_z = plan.foot_pos[plan.stance][:, 2]
    for side in (0, 1):
        runs = contact_runs(plan.stance[:, side])
        assert runs, "the walk has stance phases"
        for a, b in runs:
            seg = plan.foot_pos[a : b + 1, side]
            assert np.abs(seg - seg[0]).max() == 0.0  # a stance foot never slides
        assert plan.foot_pos[:, side, 2].min() >= pinned_z.min() - 1e-12
    assert np.all(plan.foot_vel[plan.stance] == 0.0)
    # the root path follows the estimate's horizontally (pinned feet move it by centimetres)
    assert np.abs(plan.root_pos[:, :2] - ref.est_root_pos[:, :2]).max() < 0.15


def test_the_residual_action_has_the_documented_layout():
    a = np.arange(wbc_mod.ACTION_DIM, dtype=float)
    r = wbc_mod.WbcResidual.from_action(a)
    assert r.root.tolist() == [0.0, 1.0, 2.0]
    assert r.landing.shape == (2, 2) and r.posture.shape == (hum.NUM_HINGES,)
    with pytest.raises(ValueError, match="expected"):
        wbc_mod.WbcResidual.from_action(a[:-1])


def test_the_torque_humanoid_compiles_with_its_actuators_and_rigid_soles():
    spec = hum.HumanoidSpec(1.7, 70.0, actuation="motor", rigid_sole=True)
    m = mujoco.MjModel.from_xml_string(spec.mjcf())
    assert m.nu == hum.NU and m.nv == hum.NV
    fore = m.geom("left_forefoot").id
    assert m.geom_bodyid[fore] == hum.BODY_ID[7]  # the toe box rides on the ankle body
    motor = mujoco.MjModel.from_xml_string(hum.HumanoidSpec(1.7, 70.0, actuation="motor").mjcf())
    assert np.allclose(motor.actuator_ctrlrange[:, 1],
                       hum.HumanoidSpec(1.7, 70.0).torque_limit)
    with pytest.raises(ValueError, match="actuation"):
        hum.HumanoidSpec(1.7, 70.0, actuation="muscle")


def test_the_controller_refuses_a_humanoid_it_cannot_drive():
    env = HumanoidEnv(1.7, 70.0)  # PD actuators, toe boxes on the toe bodies
    with pytest.raises(ValueError, match="rigid soles"):
        WholeBodyController(env.model, env.data, env.spec)


def test_a_reset_forgets_where_the_feet_settled():
    ref, plan, env, ctrl = _standing(0.5)
    for t in range(1, 10):
        env.step_wbc(lambda t=t: ctrl.command(plan, t))
    assert ctrl._supported == {0, 1}
    q = env.data.qpos.copy()
    q[0] += 0.10
    env.reset(None, qpos=q, qvel=np.zeros(hum.NV))
    ctrl.reset()
    env.step_wbc(lambda: ctrl.command(plan, 10))
    assert np.allclose(ctrl.footholds.settled_at[:, 0], env.data.xpos[ctrl.feet, 0], atol=0.01)


def test_the_balanced_com_path_keeps_its_zmp_over_the_standing_foot():
    from services.body import rotations as rot
    from services.body.skeleton import Skeleton
    from services.dynamics.com_path import _zmp, feasible_com, sole_corners

    fps, T = 60.0, 120
    stance = np.zeros((T, 2), dtype=bool)
    stance[:, 0] = True  # on the left foot throughout
    feet = np.zeros((T, 2, 3))
    feet[:, 0] = [0.0, 0.1, 0.07]
    feet[:, 1] = [0.3, -0.1, 0.2]
    quat = np.tile(rot.identity_quat((2,)), (T, 1, 1))
    t = np.arange(T) / fps
    com = np.column_stack([0.05 + 0.15 * np.sin(2 * np.pi * 1.5 * t),  # swings too fast to
                           np.full(T, 0.1), np.full(T, 0.9)])  # balance on one foot
    out = feasible_com(com, stance, feet, quat, 1.7, fps)
    inv_w2 = out[:, 2] / 9.81
    poly = sole_corners(Skeleton(1.7), feet[0, 0], quat[0, 0], 0)
    lo, hi = poly.min(axis=0), poly.max(axis=0)
    before = _zmp(com[:, :2], inv_w2, 1 / fps)[2:-2]
    after = _zmp(out[:, :2], inv_w2, 1 / fps)[2:-2]
    assert (before[:, 0] > hi[0] + 0.05).any()  # the estimate's path is out of reach
    assert np.all(after[:, 0] <= hi[0] + 0.02) and np.all(after[:, 0] >= lo[0] - 0.02)
    assert np.allclose(out[:, 2], com[:, 2])


def test_targets_move_with_the_real_footholds_and_landings_return_to_the_plan():
    from services.dynamics.footholds import RETURN_GAIN, Footholds, next_pins

    ref = _walk_reference()
    plan = build_plan(ref)
    pins = next_pins(plan)
    side = 0
    t = int(np.flatnonzero(plan.stance[:, side] & ~plan.stance[:, 1 - side])[0])
    assert np.array_equal(pins[t, side], plan.foot_pos[t, side, :2])
    fh = Footholds(1.0 / 60.0)
    off = np.array([0.04, -0.03])
    fh.settled(plan, t, side, plan.foot_pos[t, side, :2] + off)
    assert np.allclose(fh.offset[side], off)
    for _ in range(60):  # single support on that foot: the CoM/root shift becomes its offset
        fh.update(plan, t, [side], np.zeros(3))
    assert np.allclose(fh.shift, off, atol=1e-4)
    # the other foot is aimed at its landing with the offset less RETURN_GAIN: wholly on a
    # frame the plan has landed it, by the smoothstep of the phase during its swing (it
    # lifted off with no offset)
    from services.motion.signals import smoothstep

    other = 1 - side
    fh.update(plan, t, [side], np.zeros(3))  # the other foot is off the floor from here on
    landed = int(np.flatnonzero(plan.stance[:, other])[0])
    assert np.allclose(fh.swing_offset(plan, landed, other), (1.0 - RETURN_GAIN) * off)
    k = int(np.argmax(plan.swing_phase[:, other]))
    s = float(smoothstep(np.array(plan.swing_phase[k, other])))
    assert 0.5 < s < 1.0
    assert np.allclose(fh.swing_offset(plan, k, other), s * (1.0 - RETURN_GAIN) * off)


def test_a_foot_held_down_past_its_lift_off_is_measured_against_its_own_stance_run():
    """A foot kept on the floor after the plan lifted it (the other foot not yet down)
    that settles flat again: its offset is from the pin of the run it stood in, not from the
    next run's pin a step ahead (which would throw the CoM and root targets a step back)."""
    from services.dynamics.footholds import Footholds, next_pins
    from services.motion.soles import contact_runs

    plan = build_plan(_walk_reference())
    side = 0
    runs = contact_runs(plan.stance[:, side])
    assert len(runs) >= 2, "the walk has two stance runs of one foot"
    (_, b), (a2, _) = runs[0], runs[1]
    t = b + 1  # the plan has lifted the foot
    own, ahead = plan.foot_pos[b, side, :2], plan.foot_pos[a2, side, :2]
    assert np.linalg.norm(ahead - own) > 0.2  # a step apart
    assert np.array_equal(next_pins(plan, backwards=True)[t, side], own)
    assert np.array_equal(next_pins(plan)[t, side], ahead)
    fh = Footholds(1.0 / 60.0)
    off = np.array([0.02, -0.01])
    fh.settled(plan, t, side, own + off)
    assert np.allclose(fh.offset[side], off)
    fh.settled(plan, a2, side, ahead + off)  # settling in its next run: from that run's pin
    assert np.allclose(fh.offset[side], off)


def test_a_reset_shifts_the_targets_onto_where_the_humanoid_was_put():
    ref, plan, env, ctrl = _standing(0.5)
    ctrl.prepare(plan)
    q = env.data.qpos.copy()
    q[0:2] += [0.20, -0.10]
    env.reset(None, qpos=q, qvel=np.zeros(hum.NV))
    ctrl.reset(plan, 10)
    assert np.allclose(ctrl.footholds.shift, [0.20, -0.10], atol=0.02)
    for t in range(10, 30):  # it stands where it was put, not dragged back to the plan
        env.step_wbc(lambda t=t: ctrl.command(plan, t))
    assert np.abs(env.data.qpos[0:2] - q[0:2]).max() < 0.03
    assert env.sim_state().root_height > 0.9


def test_a_foot_planned_in_stance_but_off_the_floor_is_driven_down():
    """A swing foot at its target height: planned in stance it is still accelerated down
    (towards the contact), planned in swing it is not."""
    import dataclasses

    from services.dynamics.wbc_config import ZERO_RESIDUAL

    ref, plan, env, ctrl = _standing(0.5)
    ctrl.prepare(plan)
    d, side, t = env.data, 0, 5
    target = d.xpos[ctrl.feet[side]].copy()
    foot_pos = plan.foot_pos.copy()
    foot_pos[t, side] = target
    zero = np.zeros((plan.num_frames, 2, 3))
    at_target = dataclasses.replace(plan, foot_pos=foot_pos, foot_vel=zero, foot_acc=zero)
    ctrl.prepare(at_target)
    down = ctrl._swing_acc(at_target, t, side, ZERO_RESIDUAL, np.zeros(6))
    stance = at_target.stance.copy()
    stance[t, side] = False
    in_swing = dataclasses.replace(at_target, stance=stance)
    ctrl.prepare(in_swing)
    held = ctrl._swing_acc(in_swing, t, side, ZERO_RESIDUAL, np.zeros(6))
    assert down[2] < -5.0  # m/s², towards the floor
    assert abs(held[2]) < 1e-6
