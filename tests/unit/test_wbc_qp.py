"""The whole-body QP's fast solve (dynamics/wbc_qp.py) against the QP built the plain way:
one mj_jac per support point, the dense Hessian and every constraint row, one daqp call."""

from __future__ import annotations

import copy

import daqp
import mujoco
import numpy as np
import pytest

from services.body import humanoid as hum
from services.dynamics.contact_plan import build_plan
from services.dynamics.env import HumanoidEnv
from services.dynamics.reference import Reference, standing_reference
from services.dynamics.wbc import WholeBodyController
from services.dynamics.wbc_qp import QpSolver, QpTasks


def _states(ref: Reference, frames: range, shove: tuple[float, float] = (0.0, 0.0)
            ) -> tuple[WholeBodyController, list[tuple[np.ndarray, np.ndarray, QpTasks,
                                                        mujoco.MjData]]]:
    """Run the controller over `frames` of ref; every solve's (M, h, tasks, MjData copy)."""
    env = HumanoidEnv(ref.height_m, ref.mass_kg, actuation="motor", rigid_sole=True)
    env.reset(ref, frames.start - 1)
    if any(shove):
        v = env.data.qvel.copy()
        v[0:2] += shove
        env.reset(None, qpos=env.data.qpos.copy(), qvel=v)
    ctrl = WholeBodyController(env.model, env.data, env.spec, control_dt=env.control_dt)
    plan = build_plan(ref)
    out = []
    solve = ctrl.qp.solve

    def capture(M: np.ndarray, h: np.ndarray, tasks: QpTasks):
        out.append((M.copy(), h.copy(), tasks, copy.copy(env.data)))
        return solve(M, h, tasks)

    ctrl.qp.solve = capture
    for t in frames:
        env.step_wbc(lambda t=t: ctrl.command(plan, t))
    return ctrl, out


@pytest.fixture(scope="module")
def states() -> tuple[WholeBodyController, list]:
    """Standing (both feet flat; and shoved), and walking (one and two feet in stance)."""
    from services.motion.procedural import generate_motion

    ctrl, stand = _states(standing_reference(seconds=0.5), range(1, 12))
    _, shoved = _states(standing_reference(seconds=0.5), range(1, 12), shove=(0.4, 0.2))
    walk = Reference.from_motion(generate_motion(5, 4.0), name="walk")
    _, walking = _states(walk, range(1, 150))
    return ctrl, stand[1::5] + shoved[1::5] + walking[2::7]


def _reference(qp: QpSolver, M: np.ndarray, h: np.ndarray, tasks: QpTasks
               ) -> tuple[np.ndarray, np.ndarray]:
    """(τ (nv − 6,), φ) of the QP of wbc_qp's docstring, built entry by entry."""
    m, d, w, nv = qp.m, qp.d, qp.w, qp.nv
    pts = tasks.points
    nc = pts.shape[0]
    n = nv + 3 * nc
    jp, jr = np.zeros((3, nv)), np.zeros((3, nv))
    Jc = np.zeros((3 * nc, nv))
    for k, p in enumerate(pts):
        mujoco.mj_jac(m, d, jp, jr, p[1:], int(p[0]))
        Jc[3 * k : 3 * k + 3] = jp * w.f_scale
    H, f = np.zeros((n, n)), np.zeros(n)
    H[:nv, :nv] = np.diag(tasks.diag)
    f[:nv] = tasks.lin
    for wt, J, a in tasks.rows:
        H[:nv, :nv] += wt * J.T @ J
        f[:nv] -= wt * J.T @ a
    A = np.tile(np.eye(3), nc) * (w.f_scale / w.mass)
    S = np.zeros((3, 3 * nc))
    for k, (x, y, z) in enumerate(pts[:, 1:] - tasks.com):
        S[:, 3 * k : 3 * k + 3] = np.array([[0, -z, y], [z, 0, -x], [-y, x, 0]]) * w.f_scale
    H[nv:, nv:] = w.w_force * np.eye(3 * nc) + w.w_com * A.T @ A + w.w_angmom * S.T @ S
    f[nv:] = -w.w_com * A.T @ tasks.com_acc - w.w_angmom * S.T @ tasks.angmom_rate
    base = np.hstack([M[:6], -Jc[:, :6].T])
    feet = [np.hstack([J, np.zeros((J.shape[0], 3 * nc))]) for J, _ in tasks.eq]
    eq_b = np.concatenate([-h[:6], *(b for _, b in tasks.eq)])
    fric = np.zeros((4 * nc, n))
    for c in range(nc):
        for r, (i, s) in enumerate([(0, 1), (0, -1), (1, 1), (1, -1)]):
            fric[4 * c + r, nv + 3 * c + i] = s
            fric[4 * c + r, nv + 3 * c + 2] = -w.friction
    tau = np.hstack([M[6:], -Jc[:, 6:].T])
    rows = np.vstack([base, *feet, fric, tau])
    big = np.tile([1e9, 1e9, 0.0], nc)
    lo = np.concatenate([tasks.lo_q, -big + np.tile([0, 0, w.f_min], nc), eq_b,
                         np.full(4 * nc, -1e9), -qp.lim_dof - h[6:]])
    hi = np.concatenate([tasks.hi_q, big + np.tile([0, 0, w.f_max], nc), eq_b,
                         np.zeros(4 * nc), qp.lim_dof - h[6:]])
    sense = np.zeros(lo.shape[0], dtype=np.int32)
    sense[n : n + eq_b.shape[0]] = 5
    x, _, flag, _ = daqp.solve(H, f, rows, hi, lo, sense)
    assert flag >= 1
    return M[6:] @ x[:nv] + h[6:] - Jc[:, 6:].T @ x[nv:], x[nv:]


def _agree(qp: QpSolver, M, h, tasks) -> None:
    sol = qp.solve(M, h, tasks)
    tau, phi = _reference(qp, M, h, tasks)
    assert np.abs(sol.tau_dof - tau).max() <= 1e-6 * np.abs(tau).max()
    # (a state with no support point, both feet in the air, has no φ)
    assert np.abs(sol.phi - phi).max(initial=0.0) <= 1e-6 * max(1.0, np.abs(phi).max(initial=0.0))


def test_the_states_cover_one_and_two_feet_in_stance_and_swing_feet(states):
    _, snaps = states
    feet = {len(t.eq) for _, _, t, _ in snaps}
    assert {1, 2} <= feet
    assert any(t.rows for _, _, t, _ in snaps)  # a swing foot's (or an edge's) cost rows


def test_the_fast_solve_gives_the_plain_qps_torques(states):
    ctrl, snaps = states
    qp = ctrl.qp
    reduced = 0
    for M, h, tasks, d in snaps:
        qp.d = d
        full = qp.full_solves
        _agree(qp, M, h, tasks)
        reduced += qp.full_solves == full
    # standing and some walking states leave the torque and joint limits slack: the fast
    # solve (q̈ eliminated) gave those; the rest went to the full QP, and agree as well
    assert reduced >= 4


def test_where_a_torque_limit_binds_the_full_qp_is_solved(states):
    ctrl, snaps = states
    w = ctrl.qp.w
    for M, h, tasks, d in reversed(snaps):  # the last state the fast solve gives
        qp = QpSolver(ctrl.m, d, ctrl.qp.lim_dof.copy(), w)
        tau = qp.solve(M, h, tasks).tau_dof
        if qp.full_solves == 0:
            break
    assert qp.full_solves == 0
    k = int(np.argmax(np.abs(tau) / qp.lim_dof))
    qp.lim_dof[k] = 0.8 * abs(tau[k])  # the largest torque no longer fits
    _agree(qp, M, h, tasks)
    assert qp.full_solves == 1
    assert abs(qp.solve(M, h, tasks).tau_dof[k]) <= qp.lim_dof[k] * (1.0 + 1e-9)


def test_the_contact_jacobian_is_mujocos_at_each_point(states):
    ctrl, snaps = states
    qp = ctrl.qp
    jp, jr = np.zeros((3, hum.NV)), np.zeros((3, hum.NV))
    for _, _, tasks, d in snaps:
        qp.d = d
        Jc = qp.contact_jacobian(tasks.points)
        for k, p in enumerate(tasks.points):
            mujoco.mj_jac(qp.m, d, jp, jr, p[1:], int(p[0]))
            assert np.allclose(Jc[3 * k : 3 * k + 3], jp * qp.w.f_scale, atol=1e-10)


def test_a_foot_on_an_edge_and_a_swing_foot_agree_too(states):
    """Hand-made task sets: a stance foot on its edge (3 no-slip rows, two support points,
    its roll a cost row), with and without the other foot's swing rows."""
    import dataclasses

    ctrl, snaps = states
    qp = ctrl.qp
    flat = [s for s in snaps if s[2].eq and s[2].eq[0][0].shape[0] == 6]  # first foot flat
    two = [s for s in flat if len(s[2].eq) == 2]
    one = [s for s in flat if len(s[2].eq) == 1 and s[2].rows]
    for (M, h, tasks, d), swing in ((two[-1], False), (one[-1], True)):
        qp.d = d
        (J, b), *rest = tasks.eq
        roll = (100.0, J[3:], np.array([0.5, -0.2, 0.1]))
        pts = np.vstack([tasks.points[:2], tasks.points[4:]])
        edge = dataclasses.replace(tasks, eq=[(J[:3], b[:3]), *rest], points=pts,
                                   rows=[*(tasks.rows if swing else []), roll])
        _agree(qp, M, h, edge)
