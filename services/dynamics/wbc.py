"""The whole-body inverse-dynamics controller under DynamicsNet: one QP per 60 Hz control step.

Variables x = [q̈ (75), φ (3 per support point)], the support forces in units of a quarter of
the body weight (so both blocks are of order one). Solved once per control step between
mj_step1 and mj_step2 (`HumanoidEnv.step_wbc`) by daqp, a dense dual active-set solver, with
q̈ eliminated exactly where no inequality on it binds (wbc_qp.py); the torques are held over
the physics substeps. This module sets the task targets, wbc_qp.py builds and solves the QP.

Equalities:
* the floating base, M[:6] q̈ + h[:6] = Jcᵀ[:6] f: no actuation at the root, so the only
  forces that move the body as a whole are gravity and the contact forces;
* per stance foot, the foot's 6-D acceleration at the centre of its support points: for a
  sole flat on the floor zero (what the contact enforces) but for a horizontal PD back to
  where it settled (soft friction creeps), and for a foot on an edge no slip of the edge
  (−kd v), with its roll onto the sole a cost.
Inequalities: per support point a friction pyramid (μ = FRICTION) and a unilateral normal
force ≥ MIN_CORNER_FORCE_N (the points span the sole, so the centre of pressure stays inside
it), the torque limits |τ| ≤ torque_limit, and bounds on q̈ that keep every joint off its
limits. Costs: the centre of mass on a balanceable version of the plan's path (com_path.py;
its acceleration is Σf/m + g), damping of the centroidal angular momentum, the root position
(the plan's global path) and orientation, posture PD on the plan's hinge angles and rates,
swing-foot position and orientation, regularisation.

The targets move with the real footholds (footholds.py); a foot the plan puts in stance that
is still off the floor is driven below it (contact seeking). Capture point: when the pelvis's
ξ = p + v/ω₀ runs ahead of the plan's by more than CAPTURE_DEADBAND_M, the swing foot's landing
moves by that error (scaled by the swing phase), so a push is answered with a step. A failed
solve falls back to PD + gravity compensation for that step; `stats` counts them.
"""

from __future__ import annotations

import math
import time

import mujoco
import numpy as np

from services.body import humanoid as hum
from services.body.skeleton import FOOT_JOINTS
from services.dynamics.com_path import feasible_com
from services.dynamics.contact_plan import ContactPlan
from services.dynamics.footholds import Footholds
from services.dynamics.wbc_config import (
    ACTION_DIM,
    ACTION_LAYOUT,
    ZERO_RESIDUAL,
    WbcGains,
    WbcResidual,
    WbcStats,
)
from services.dynamics.wbc_qp import QpSolver, QpTasks, QpWeights

__all__ = ["ACTION_DIM", "ACTION_LAYOUT", "WbcGains", "WbcResidual", "WbcStats",
           "WholeBodyController"]

FRICTION = 0.7  # pyramid coefficient, under the floor's 1.0 (the pyramid is inside the cone)
MIN_CORNER_FORCE_N = 5.0
SOLE_INSET = 0.10
LIMIT_MARGIN = 0.03  # rad kept from every joint limit
FLAT_COS = math.cos(math.radians(8.0))  # a stance foot tilted less than 8° is flat
# a flat stance foot is down on its whole sole when both boxes reach within this of the floor
# (the soft contacts leave a box that carries little load a millimetre or two above it)
SOLE_GAP_M = 0.005
CAPTURE_DEADBAND_M = 0.03
CAPTURE_MAX_M = 0.30
# a foot the plan puts in stance that is off the floor is driven below it at this speed
SEEK_DEPTH_M = 0.02
SEEK_MPS = 0.2
ORI_GAIN = 0.25  # share of the swing position gain the swing foot's orientation gets
MAX_CORNER_FORCE = 20.0  # quarter body weights
_BOTTOM = np.array([[sx, sy, -1.0] for sx in (-1, 1) for sy in (-1, 1)])

class WholeBodyController:
    """The QP controller of one torque-actuated HumanoidEnv (see the module docstring)."""

    def __init__(self, model: mujoco.MjModel, data: mujoco.MjData, spec: hum.HumanoidSpec,
                 gains: WbcGains | None = None, control_dt: float = 1.0 / 60.0) -> None:
        if model.nv != hum.NV or model.nu != hum.NU:
            raise ValueError(f"model has nv={model.nv}, nu={model.nu}; expected the humanoid")
        if not spec.rigid_sole or spec.actuation != "motor":
            raise ValueError("the whole-body controller needs a humanoid with rigid soles and "
                             f"motor actuation, got rigid_sole={spec.rigid_sole}, "
                             f"actuation={spec.actuation!r}")
        self.m, self.d = model, data
        self.g = gains or WbcGains()
        self.stats = WbcStats()
        self.weight_n = spec.mass_kg * 9.81
        self.height_m = spec.height_m
        self.f_scale = self.weight_n / 4.0
        # actuator k drives DoF dof[k]; the QP works in DoF order
        self.dof = np.array([model.jnt_dofadr[model.actuator_trnid[k, 0]] for k in range(hum.NU)])
        lim = spec.torque_limit
        self.lim_dof = np.zeros(hum.NV - 6)
        self.lim_dof[self.dof - 6] = lim
        self.lim = lim  # actuator order
        self._neg_lim = -lim
        self._dof_rows = self.dof - 6  # actuator k's row of the QP's hinge torques
        self.root = int(hum.BODY_ID[0])
        self.feet = [int(hum.BODY_ID[j]) for j in FOOT_JOINTS]
        # per side: (geom id, body id) of the rear-foot and the toe box
        self._foot_geoms = [
            [(model.geom(f"{s}_{part}").id, int(model.geom_bodyid[model.geom(f"{s}_{part}").id]))
             for part in ("rearfoot", "forefoot")] for s in ("left", "right")]
        self.hinge_q = hum.QPOS_HINGE_ADR
        self.hinge_v = hum.QVEL_HINGE_ADR
        self._M = np.zeros((hum.NV, hum.NV))
        g = self.g  # the q̈ cost's diagonal: regularisation, root, orientation, posture
        self._diag = np.full(hum.NV, g.w_reg)
        self._diag[0:3] += g.w_root
        self._diag[3:6] += g.w_ori
        self._diag[self.hinge_v] += g.w_posture
        self.qp = QpSolver(model, data, self.lim_dof, QpWeights(
            self.f_scale, spec.mass_kg, g.w_force, g.w_com, g.w_angmom, FRICTION,
            MIN_CORNER_FORCE_N / self.f_scale, MAX_CORNER_FORCE))
        self.control_dt = control_dt
        self.q_lo = hum.JOINT_RANGE[:, 0] + LIMIT_MARGIN
        self.q_hi = hum.JOINT_RANGE[:, 1] - LIMIT_MARGIN
        self._jd = np.zeros((6, hum.NV))
        self._bias, self._passive = data.qfrc_bias, data.qfrc_passive  # views, fixed
        self._lo0 = np.full(hum.NV, -1e9)  # q̈ bounds of the root (none), copied per step
        self._hi0 = np.full(hum.NV, 1e9)
        # per side the (rear-foot, toe) boxes and their bottom corners in their own frames
        self._side_geoms = [np.array([g for g, _ in side]) for side in self._foot_geoms]
        self._side_bottom = [_BOTTOM * model.geom_size[g][:, None, :] for g in self._side_geoms]
        # the four foot boxes (left rear-foot, left toe, right rear-foot, right toe) at once
        self._geoms4 = np.concatenate(self._side_geoms)
        self._body4 = np.array([b for side in self._foot_geoms for _, b in side], dtype=float)
        self._bottom4 = np.concatenate(self._side_bottom)
        self._omega0 = math.sqrt(9.81 / max(0.5, 0.55 * float(model.stat.extent)))
        # the last solve's contact points (world) and forces on them, N
        self.last_forces = np.zeros((0, 3))
        self.last_corners = np.zeros((0, 3))
        self._plan: ContactPlan | None = None  # the plan `prepare` was run for
        self._supported: set[int] = set()  # stance feet flat on the floor
        self.footholds = Footholds(control_dt)

    # -- kinematic helpers -------------------------------------------------------------------

    def _point_jac(self, body: int, point: np.ndarray, dot: bool = False
                   ) -> tuple[np.ndarray, np.ndarray]:
        """(J (6, nv) rows [linear; angular] at a world point on body, J̇ q̇ (6,))."""
        m, d = self.m, self.d
        J = np.empty((6, hum.NV))
        mujoco.mj_jac(m, d, J[:3], J[3:], point, body)
        if not dot:
            return J, np.zeros(6)
        Jd = self._jd
        mujoco.mj_jacDot(m, d, Jd[:3], Jd[3:], point, body)
        return J, Jd @ d.qvel

    def _box_bottoms(self) -> np.ndarray:
        """World positions (2, 2, 4, 3), per side, of the bottom corners (x−y−, x−y+, x+y−,
        x+y+) of a foot's rear-foot and toe box."""
        g = self._geoms4
        R = self.d.geom_xmat[g].reshape(4, 3, 3)
        out = self.d.geom_xpos[g][:, None, :] + self._bottom4 @ R.transpose(0, 2, 1)
        return out.reshape(2, 2, 4, 3)

    def _sole_down(self, side: int, contacts: np.ndarray, bottoms: np.ndarray) -> bool:
        """A touching foot is down on its whole sole: tilted less than 8° and both boxes'
        lowest bottom corners (`bottoms` (2, 4, 3), `_box_bottoms`) within SOLE_GAP_M of the
        floor at its contacts."""
        if float(self.d.xmat[self.feet[side], 8]) <= FLAT_COS:
            return False
        floor = min(contacts[:, 3].tolist()) + SOLE_GAP_M  # a few points: Python's min
        rear, toe = bottoms[:, :, 2].tolist()
        return min(rear) < floor and min(toe) < floor

    def _inset_sole(self, side: int, bottoms: np.ndarray) -> np.ndarray:
        """Rows (body, x, y, z) of a flat stance foot's support points: the sole rectangle's
        corners (heel of the rear-foot box, tip of the toe box) moved SOLE_INSET of the way
        towards its centre, so the planned centre of pressure keeps a margin from the edges
        (the real contacts are soft; a centre of pressure planned on an edge tips the foot)."""
        pts = np.empty((4, 4))
        pts[:, 0] = self._foot_geoms[side][0][1]
        xyz = pts[:, 1:]
        xyz[:2] = bottoms[0, :2]
        xyz[2:] = bottoms[1, 2:]
        centre = xyz.sum(axis=0) / 4.0
        xyz[:] = centre + (1.0 - SOLE_INSET) * (xyz - centre)
        xyz[:, 2] = min(0.0, *xyz[:, 2].tolist())
        return pts

    @staticmethod
    def _rot_error(target_quat: np.ndarray, quat: np.ndarray, mat: np.ndarray) -> np.ndarray:
        """World axis-angle (3,) rotating `quat` (matrix `mat`) onto `target_quat`."""
        e = np.zeros(3)
        mujoco.mju_subQuat(e, np.ascontiguousarray(target_quat), np.ascontiguousarray(quat))
        return mat @ e

    # -- the QP ------------------------------------------------------------------------------

    def command(self, plan: ContactPlan, t: int, residual: WbcResidual = ZERO_RESIDUAL
                ) -> np.ndarray:
        """Actuator torques (69,) N·m for the step that reaches plan frame t, from the state
        in MjData (call between mj_step1 and mj_step2; `HumanoidEnv.step_wbc`)."""
        t0 = time.perf_counter()
        m, d = self.m, self.d
        self.stats.solves += 1
        mujoco.mj_fullM(m, d, self._M)
        h = self._bias - self._passive
        if self._plan is not plan:
            self.prepare(plan)
        stance, swing, corners = self._contact_sets(plan, t)
        self.footholds.update(plan, t, stance, self._com_plan[t])
        tasks = self.tasks(plan, t, residual, stance, swing, corners)
        sol = self.qp.solve(self._M, h, tasks)
        self.stats.solve_s += time.perf_counter() - t0
        if sol is None:
            self.stats.fallbacks += 1
            self.last_forces = np.zeros((0, 3))
            self.last_corners = np.zeros((0, 3))
            return self.fallback(plan, t)
        self.last_forces = sol.phi.reshape(-1, 3) * self.f_scale
        self.last_corners = tasks.points[:, 1:]
        return np.minimum(np.maximum(sol.tau_dof[self._dof_rows], self._neg_lim), self.lim)

    def tasks(self, plan: ContactPlan, t: int, residual: WbcResidual, stance: list[int],
              swing: list[int], corners: list[np.ndarray]) -> QpTasks:
        """This state's task targets in QP form (wbc_qp.QpTasks) for the contact sets of
        `_contact_sets`."""
        if self._plan is not plan:
            self.prepare(plan)
        tasks = self._motion_tasks(plan, t, residual, swing)
        self._stance_tasks(tasks, stance, corners)
        if corners:
            tasks.points = np.concatenate(corners)
            self._centroidal_targets(tasks, plan, t)
        return tasks

    def _motion_tasks(self, plan: ContactPlan, t: int, residual: WbcResidual,
                      swing: list[int]) -> QpTasks:
        """Costs on q̈: regularisation, root position and orientation, posture (diagonal),
        swing feet (rows)."""
        d, g, nv = self.d, self.g, hum.NV
        qv = d.qvel
        lin = np.zeros(nv)
        lin[0:3] = -g.w_root * self._root_acc(plan, t, residual)
        R0 = d.xmat[self.root].reshape(3, 3)
        e = self._rot_error(plan.root_quat[t], d.xquat[self.root], R0)
        alpha = R0.T @ (g.ori_kp * e + g.ori_kd * (plan.root_ang_vel[t] - R0 @ qv[3:6]))
        lin[3:6] = -g.w_ori * alpha
        q_t = np.minimum(np.maximum(plan.hinge_pos[t] + residual.posture, self.q_lo), self.q_hi)
        q, v = d.qpos[self.hinge_q], qv[self.hinge_v]
        qdd = (plan.hinge_acc[t] + g.posture_kp * _wrap(q_t - q)
               + g.posture_kd * (plan.hinge_vel[t] - v))
        lin[self.hinge_v] = -g.w_posture * qdd
        rows = []
        for side in swing:
            J, bias = self._point_jac(self.feet[side], d.xpos[self.feet[side]], dot=True)
            rows.append((g.w_swing, J, self._swing_acc(plan, t, side, residual, J @ qv) - bias))
        lo, hi = self._acc_bounds(q, v)
        return QpTasks(self._diag, lin, rows, [], np.zeros((0, 4)), np.zeros(3), np.zeros(3),
                       np.zeros(3), lo, hi)

    def _stance_tasks(self, tasks: QpTasks, stance: list[int], corners: list[np.ndarray]
                      ) -> None:
        """Per stance foot its no-slip equalities (a foot on an edge adds its roll onto the
        sole as a cost row)."""
        d, g = self.d, self.g
        qv = d.qvel
        for side, pts in zip(stance, corners, strict=True):
            body = self.feet[side]
            J, bias = self._point_jac(body, pts[:, 1:].sum(axis=0) / pts.shape[0], dot=True)
            v = J @ qv
            if side in self._supported:  # flat on the floor: held still, and back to where it
                a = np.zeros(6)  # settled horizontally if the soft friction let it creep
                creep = d.xpos[body, :2] - self.footholds.settled_at[side]
                a[:2] = -g.stance_kp * creep - g.stance_kd * v[:2]
                tasks.eq.append((J, a - bias))
                continue
            # on an edge: no slip of the edge (3 rows); the roll onto the sole is a cost, so a
            # heel strike can roll flat under the ankle
            tasks.eq.append((J[:3], -g.stance_kd * v[:3] - bias[:3]))
            n_sole = d.xmat[body].reshape(3, 3)[:, 2]
            alpha = (g.flat_kp * np.array([n_sole[1], -n_sole[0], 0.0])  # n_sole × z
                     - g.flat_kd * v[3:] - bias[3:])
            tasks.rows.append((g.w_flat, J[3:], alpha))

    def _acc_bounds(self, q: np.ndarray, v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Bounds (75,) on q̈ that keep every hinge (angles q, rates v (69,)) inside its range
        over the next control step (MuJoCo's limit forces are outside the model; a joint
        pushed into its limit makes the planned dynamics wrong): q + q̇ dt + ½ q̈ dt² within
        [lo, hi] − LIMIT_MARGIN."""
        dt = self.control_dt
        k = 2.0 / (dt * dt)
        vdt = v * dt
        lo = self._lo0.copy()
        hi = self._hi0.copy()
        lo[self.hinge_v] = np.minimum(0.0, k * (self.q_lo - q - vdt))
        hi[self.hinge_v] = np.maximum(0.0, k * (self.q_hi - q - vdt))
        return lo, hi

    def reset(self, plan: ContactPlan | None = None, t: int = 0) -> None:
        """Forget the feet's contact history (after the humanoid is put somewhere new); with
        the plan and the frame it was put at, its horizontal offset from the plan's balanced
        root becomes the targets' shift, so the first steps after a reset do not pull it back
        across the floor."""
        self._supported = set()
        self.footholds.reset()
        if plan is not None:
            if self._plan is not plan:
                self.prepare(plan)
            root = plan.root_pos[t, :2] + self._root_shift[t, :2]
            self.footholds.start_at(self.d.qpos[0:2] - root)

    def prepare(self, plan: ContactPlan, keep_history: bool = False) -> None:
        """The plan's centre-of-mass path (mj_comPos of each frame's pose on its root path,
        on a scratch MjData) made balanceable (com_path.feasible_com), and the horizontal
        shift of the root path that goes with it. A new plan starts with no contact history,
        unless `keep_history` (the next window of one session: the feet stand where they
        stood)."""
        if self._plan is not None and plan is not self._plan and not keep_history:
            self.reset()
        T = plan.num_frames
        poses = np.empty((T, hum.NQ))  # every frame's qpos (root, hinges: all of it)
        poses[:, 0:3] = plan.root_pos
        poses[:, 3:7] = plan.root_quat
        poses[:, self.hinge_q] = plan.hinge_pos
        scratch = mujoco.MjData(self.m)
        qpos, root_com = scratch.qpos, scratch.subtree_com[self.root]  # views, fixed
        com = np.empty((T, 3))
        for t in range(T):
            qpos[:] = poses[t]
            mujoco.mj_kinematics(self.m, scratch)
            mujoco.mj_comPos(self.m, scratch)
            com[t] = root_com
        if self.g.balance_path:
            feasible = feasible_com(com, plan.stance, plan.foot_pos, plan.foot_quat,
                                    self.height_m, plan.fps)
        else:
            feasible = com
        self._com_plan = feasible
        self._com_plan_vel = np.gradient(feasible, 1.0 / plan.fps, axis=0)
        self._com_plan_acc = np.gradient(self._com_plan_vel, 1.0 / plan.fps, axis=0)
        self._root_shift = feasible - com
        self._root_shift[:, 2] = 0.0
        self._root_shift_vel = np.gradient(self._root_shift, 1.0 / plan.fps, axis=0)
        self.footholds.prepare(plan)
        self._plan = plan

    def _centroidal_targets(self, tasks: QpTasks, plan: ContactPlan, t: int) -> None:
        """The centre of mass tracks the plan's (its acceleration is Σf/m + g exactly), and
        the centroidal angular momentum is damped (L̇ = Σ (p − c) × f)."""
        m, d, g = self.m, self.d, self.g
        mujoco.mj_subtreeVel(m, d)
        c = d.subtree_com[self.root].copy()
        cdot = d.subtree_linvel[self.root]
        L = d.subtree_angmom[self.root]
        target = self._com_plan[t].copy()
        target[:2] += self.footholds.shift
        a_com = (self._com_plan_acc[t] + g.com_kp * (target - c)
                 + g.com_kd * (self._com_plan_vel[t] - cdot))
        tasks.com = c
        tasks.com_acc = a_com - np.array([0.0, 0.0, -9.81])
        tasks.angmom_rate = -g.angmom_kd * L

    def fallback(self, plan: ContactPlan, t: int) -> np.ndarray:
        """PD on the plan's hinge angles plus gravity and bias compensation: torques (69,)
        N·m and the hinge accelerations (69,) they aim at."""
        d, g = self.d, self.g
        h = d.qfrc_bias - d.qfrc_passive
        M = self._M
        target = np.clip(plan.hinge_pos[t], self.q_lo, self.q_hi)
        qdd = (g.posture_kp * _wrap(target - d.qpos[self.hinge_q])
               + g.posture_kd * (plan.hinge_vel[t] - d.qvel[self.hinge_v]))
        diag = M[self.hinge_v, self.hinge_v]
        tau = diag * qdd + h[self.hinge_v]
        return np.clip(tau, -self.lim, self.lim)

    # -- task targets ------------------------------------------------------------------------

    def _contact_sets(self, plan: ContactPlan, t: int
                      ) -> tuple[list[int], list[int], list[np.ndarray]]:
        """Feet in stance (planned stance and touching the floor in MuJoCo's collision of
        this state; a touching foot planned to lift stays down while the other is not in
        stance, so the body never leaves the floor in walking), feet in swing, and each stance
        foot's support points as rows (body, x, y, z): the contacts MuJoCo found, or the inset
        sole of a foot flat on the floor."""
        d = self.d
        n = d.ncon
        if n:  # per foot box (left rear-foot, left toe, right ...) the contacts it is in, in
            con = d.contact  # contact order: the rows of each side, box by box
            box, k = np.nonzero((con.geom[:n, :, None] == self._geoms4).any(axis=1).T)
            rows = np.empty((k.shape[0], 4))
            rows[:, 0] = self._body4[box]
            rows[:, 1:] = con.pos[:n][k]
            nl = int(np.count_nonzero(box < 2))
            touching = [rows[:nl], rows[nl:]]
        else:
            touching = [np.zeros((0, 4)), np.zeros((0, 4))]
        stance_t = plan.stance[t]
        planned = [bool(stance_t[s]) and len(touching[s]) > 0 for s in (0, 1)]
        for s in (0, 1):  # a foot leaves the floor only once the other one carries the body
            if not planned[s] and len(touching[s]) and not planned[1 - s]:
                planned[s] = True
        stance, swing, corners = [], [], []
        supported: set[int] = set()
        bottoms = self._box_bottoms() if planned[0] or planned[1] else None
        for side in (0, 1):
            if planned[side]:
                stance.append(side)
                pts = touching[side]
                if self._sole_down(side, pts, bottoms[side]):  # heel and toe box down
                    pts = self._inset_sole(side, bottoms[side])
                    supported.add(side)
                    if side not in self._supported:  # settled flat: pinned here
                        self.footholds.settled(plan, t, side, d.xpos[self.feet[side], :2])
                corners.append(pts)
            else:
                swing.append(side)
        self._supported = supported
        return stance, swing, corners

    def capture_error(self, plan: ContactPlan, t: int) -> np.ndarray:
        """Horizontal capture-point error (2,) of the simulation against the plan, m."""
        d = self.d
        p, v = d.qpos[0:2], d.qvel[0:2]
        xi = p + v / self._omega0
        p_ref = (plan.root_pos[t, :2] + self._root_shift[t, :2]  # the balanced path's root
                 + self.footholds.shift)
        v_ref = plan.root_vel[t, :2] + self._root_shift_vel[t, :2]
        xi_ref = p_ref + v_ref / self._omega0
        err = xi - xi_ref
        norm = float(np.linalg.norm(err))
        if norm <= CAPTURE_DEADBAND_M:
            return np.zeros(2)
        return err * (min(norm, CAPTURE_MAX_M) - CAPTURE_DEADBAND_M) / norm

    def _root_acc(self, plan: ContactPlan, t: int, residual: WbcResidual) -> np.ndarray:
        d, g = self.d, self.g
        p_t = plan.root_pos[t] + self._root_shift[t] + residual.root
        p_t[:2] += self.footholds.shift
        v_t = plan.root_vel[t] + self._root_shift_vel[t]
        return (plan.root_acc[t] + g.root_kp * (p_t - d.qpos[0:3])
                + g.root_kd * (v_t - d.qvel[0:3]))

    def _swing_acc(self, plan: ContactPlan, t: int, side: int, residual: WbcResidual,
                   vel: np.ndarray) -> np.ndarray:
        """Desired 6-D acceleration of a swing foot's ankle: plan target (+ landing residual
        and capture step, grown with the swing phase), PD in position and orientation."""
        d, g = self.d, self.g
        body = self.feet[side]
        target = plan.foot_pos[t, side].copy()
        target[:2] += self.footholds.swing_offset(plan, t, side)
        if not plan.stance[t, side]:  # grown over the swing; a late landing (the plan has
            # landed the foot, it is still in the air) aims at the plan's re-anchored pin:
            # measured, carrying the capture step on into it fell more often
            phase = float(plan.swing_phase[t, side])
            target[:2] += phase * (residual.landing[side]
                                   + g.capture_gain * self.capture_error(plan, t))
        vel_t = plan.foot_vel[t, side].copy()
        if plan.stance[t, side]:  # planned to stand but off the floor: seek the contact
            target[2] -= SEEK_DEPTH_M
            vel_t[2] = -SEEK_MPS
        lin = (plan.foot_acc[t, side] + g.swing_kp * (target - d.xpos[body])
               + g.swing_kd * (vel_t - vel[:3]))
        R = d.xmat[body].reshape(3, 3)
        e = self._rot_error(plan.foot_quat[t, side], d.xquat[body], R)
        ang = g.swing_kp * ORI_GAIN * e - g.swing_kd * math.sqrt(ORI_GAIN) * vel[3:]
        return np.concatenate([lin, ang])


def _wrap(a: np.ndarray) -> np.ndarray:
    return (a + np.pi) % (2.0 * np.pi) - np.pi
