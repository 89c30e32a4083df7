"""Model-based balance feedforward: the base on which DynamicsNet's residual acts.

PD tracking alone cannot keep a floating-base humanoid upright: the root is unactuated, so
every correction of its pose has to come from the feet pushing on the ground. Once per control
step this module computes joint torques that make the stance legs do that. The stance feet are
those touching the floor in the simulation *and* loaded by the person (the insole's contact at
that frame; without insoles the simulation's alone): a foot the insole reports lifted gets no
share of the weight even while the simulated one still touches, so the humanoid lets go of it
when the person did (40 unseen sessions, with a policy trained on simulated contact alone:
G-MPJPE 551 -> 500 mm, vGRF error 21.6 -> 20.5 % BW, sliding 4.08 -> 3.97 mm/frame, frames
simulated 87.7 -> 87.5 %).

1. Weight support (a Jacobian-transpose "virtual wrench"): the generalised force the root
   needs (its bias — gravity and Coriolis — from `mj_rne`, plus an optional PD on the root's
   position relative to the stance feet) is produced by ground wrenches on the stance feet,
   J_c,rootᵀ λ = W by weighted least squares (load split as the insoles' vGRF, or equally
   without insoles), kept physical (vertical force ≥ 0, friction cone, centre of pressure
   within the foot); the joints carry them: τ = bias_joints − J_c,jointsᵀ λ. Swing limbs get
   plain gravity compensation.
2. Root orientation: a PD torque on the pelvis towards the estimate's root rotation, applied
   through the stance hips (their reaction goes down the stance legs to the ground).

The torques reach the humanoid through its PD actuators as target offsets τ / kp: every joint
is still PD-driven and no residual or external force exists anywhere.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import mujoco
import numpy as np

from services.body import humanoid as hum
from services.body.skeleton import FOOT_JOINTS
from services.dynamics.reference import Reference

__all__ = ["BalanceAssist", "BalanceGains"]

HIP_JOINTS = (1, 2)  # SMPL left_hip, right_hip
_RIDGE = 1e-6 * np.eye(6)  # regularises the contact wrench's normal equations


@dataclass(frozen=True)
class BalanceGains:
    """Feedback gains of the root (accelerations per unit error) and contact limits."""

    # root position relative to the stance feet (1/s², 1/s): off by default, because the
    # estimate's foot placement is too noisy to steer by (measured: more falls)
    pos_kp: float = 0.0
    pos_kd: float = 0.0
    rot_kp: float = 7.0  # N·m/rad per kg, root orientation (through the stance hips)
    rot_kd: float = 0.7  # N·m·s/rad per kg, root angular velocity
    friction: float = 0.7  # friction cone bound on the tangential force
    cop_m: float = 0.06  # |moment| ≤ f_z · cop_m about the ankle (centre of pressure bound)
    max_offset: float = 0.5  # rad, bound on each target offset τ / kp

    def as_dict(self) -> dict[str, float]:
        return asdict(self)


class BalanceAssist:
    """Balance feedforward for one HumanoidEnv's model and data (see the module docstring)."""

    def __init__(self, model: mujoco.MjModel, data: mujoco.MjData, kp: np.ndarray,
                 gains: BalanceGains | None = None) -> None:
        self.model, self.data = model, data
        self.gains = gains or BalanceGains()
        self._kp = np.asarray(kp, dtype=np.float64)
        self._feet = [int(hum.BODY_ID[j]) for j in FOOT_JOINTS]
        self._root = int(hum.BODY_ID[0])
        self._jac = np.zeros((2, 6, hum.NV))  # per stance foot: [linear; angular] Jacobian
        self._bias = np.zeros(hum.NV)
        self._M = np.zeros((hum.NV, hum.NV))
        self._hinges = hum.QVEL_HINGE_ADR
        self._mass = float(model.body_subtreemass[0])
        # Hip hinges per side: actuator indices and MuJoCo joint ids.
        self._hip_hinges = [np.arange(3 * (j - 1), 3 * j) for j in HIP_JOINTS]
        self._hip_joints = [np.array([model.joint(hum.HINGE_NAMES[k]).id for k in ks])
                            for ks in self._hip_hinges]

    def torques(self, ref: Reference, t: int, contact: np.ndarray) -> np.ndarray:
        """Feedforward hinge torques (69,) N·m for the step reaching frame t of `ref`, given the
        simulated foot contacts (2,) of the current state (stance: these and the insoles')."""
        m, d, g = self.model, self.data, self.gains
        mujoco.mj_rne(m, d, 0, self._bias)
        tau = self._bias[self._hinges].copy()  # gravity (and Coriolis) compensation
        loaded = ref.insole_contact[t] > 0.5 if ref.has_insoles else np.ones(2, dtype=bool)
        stance = [i for i in range(2) if contact[i] > 0.5 and loaded[i]]
        if not stance:
            return tau
        if ref.has_insoles:  # (Python floats: numpy's per-call cost on two numbers dominates)
            load = [max(float(ref.insole_grf[t, i]), 1.0) for i in stance]
            share = [min(max(x / sum(load), 0.1), 1.0) for x in load]
            share = np.array(share) / sum(share)
        else:  # without insoles the stance feet share the load equally
            share = np.full(len(stance), 1.0 / len(stance))
        # Weight support: a desired generalised force on the root (its bias, and a correction
        # of its position relative to the stance feet), produced by ground wrenches on the
        # stance feet: W = Σ Aᵢ λᵢ by weighted least squares, then kept physical.
        W = self._bias[:6].copy()
        if g.pos_kp or g.pos_kd:  # (off by default: the mass matrix costs a fifth of a step)
            root = d.xpos[self._root]
            e = np.zeros(3)
            for i in stance:
                e += (d.xpos[self._feet[i]] - root) - ref.joint_rel[t, FOOT_JOINTS[i]]
            e /= len(stance)
            acc = g.pos_kp * e + g.pos_kd * (ref.key_vel[t, 0] - d.qvel[hum.QVEL_ROOT_LIN])
            mujoco.mj_fullM(m, d, self._M)
            W += self._M[:6, :3] @ acc
        blocks, jac = [], []
        for k, i in enumerate(stance):
            J = self._jac[k]  # (6, nv): foot twist from qvel
            mujoco.mj_jacBody(m, d, J[:3], J[3:], self._feet[i])
            jac.append(J[:, self._hinges])
            blocks.append(J[:, :6].T)  # (6, 6): the root rows of Jᵀ
        A = np.hstack(blocks)
        Wt = np.repeat(share, 6)
        lam = Wt * (A.T @ np.linalg.solve((A * Wt) @ A.T + _RIDGE, W))
        for k, J in enumerate(jac):
            f, mom = lam[6 * k:6 * k + 3].copy(), lam[6 * k + 3:6 * k + 6].copy()
            f[2] = max(f[2], 0.0)
            ft = np.hypot(f[0], f[1])
            if ft > g.friction * f[2]:
                f[:2] *= g.friction * f[2] / max(ft, 1e-9)
            lim = g.cop_m * f[2]
            mh = np.hypot(mom[0], mom[1])
            if mh > lim:
                mom[:2] *= lim / max(mh, 1e-9)
            mom[2] = min(max(mom[2], -lim), lim)
            tau -= J[:3].T @ f + J[3:].T @ mom  # J: the hinge columns
        # Root orientation: a torque on the pelvis from the stance hips (their reaction goes
        # down the stance legs to the ground).
        R = d.xmat[self._root].reshape(3, 3)
        R_ref = np.empty(9)
        mujoco.mju_quat2Mat(R_ref, ref.global_quat[t, 0])
        quat = np.empty(4)
        mujoco.mju_mat2Quat(quat, (R_ref.reshape(3, 3) @ R.T).ravel())
        rv = np.empty(3)
        mujoco.mju_quat2Vel(rv, quat, 1.0)
        w_sim = R @ d.qvel[hum.QVEL_ROOT_ANG]
        alpha = g.rot_kp * rv + g.rot_kd * (ref.est_ang_vel[t, 0] - w_sim)
        torque = self._mass * alpha
        for i, w in zip(stance, share, strict=True):
            k = self._hip_hinges[i]
            axes = d.xaxis[self._hip_joints[i]]  # (3, 3): world axes of the hip's hinges
            # hinge torques τ act on the pelvis as −Σ τ_k a_k: solve for −torque.
            tau[k] += np.linalg.solve(axes.T, -w * torque)
        return tau

    def offsets(self, ref: Reference, t: int, contact: np.ndarray) -> np.ndarray:
        """The torques as PD target offsets τ / kp (69,) rad, bounded by `max_offset`."""
        lim = self.gains.max_offset
        return np.clip(self.torques(ref, t, contact) / self._kp, -lim, lim)
