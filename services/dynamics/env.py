"""The DynamicsNet simulation environment: the subject's MuJoCo humanoid driven by PD targets.

`HumanoidEnv` is the physics layer: one model and one data; `reset` puts the humanoid in a
reference state, `step(targets)` sets the 69 actuator targets (hinge angles, rad; the position
actuators apply τ = kp (θ* − θ) − kd θ̇ clipped at their force limits) and runs
physics_hz / control_hz substeps with the implicitfast integrator. No code path writes
`xfrc_applied` or `qfrc_applied`: there are no residual or external forces.

Timing convention. The simulated state after the step that consumed the estimate of frame t is
the simulated frame t. The policy deciding that step sees `observation(ref, t)` (the sensors and
estimate of frame t against the current simulated state, frame t − 1) and its targets are the
estimate's hinge angles of frame t plus its residual. This is causal: frame t needs only the
sensors up to t.

Observation (`OBS_LAYOUT`, `OBS_DIM` = 1198), float32:
  sensors     57  raw sensor features of frame t (kinematics.features.sensor_features)
  diff       222  D_t, state_difference.DIFF_LAYOUT
  self       225  SELF_LAYOUT: root height above the terrain (1), root rotation in the heading
                  frame as 6D (6), root linear and angular velocity in the heading frame (3 + 3),
                  hinge angles (69), hinge velocities × 0.1 (69), the 24 joint positions relative
                  to the root in the heading frame (72), foot contact flags left, right (2)
  target_diff 69  the estimate's hinge targets of frame t minus the simulated hinge angles
  height_map 625  terrain.height_map around the root in its heading frame (zeros when flat)

`TrackingEnv` (services.dynamics.tracking) is the training episode on top, with its reward and
termination in services.dynamics.rewards.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any

import mujoco
import numpy as np

from services.body import humanoid as hum
from services.body.skeleton import FOOT_JOINTS, NUM_JOINTS, TOE_JOINTS
from services.dynamics.balance import BalanceAssist
from services.dynamics.reference import EstFrame, Reference
from services.dynamics.state_difference import (
    DIFF_DIM,
    SimState,
    heading_matrix,
    layout_slices,
    sixd,
    state_difference,
    yaw_of,
)
from services.dynamics.terrain import MAP_DIM, Terrain, height_map
from services.kinematics.features import NUM_INPUTS
from services.sensors.insole import contact_threshold

__all__ = [
    "OBS_DIM", "OBS_LAYOUT", "OBS_SLICES", "SELF_DIM", "SELF_LAYOUT", "SELF_SLICES",
    "BaseControl", "EstFrame", "HumanoidEnv", "SimState", "StepResult", "self_state",
]

PHYSICS_HZ = 240
CONTROL_HZ = 60
HINGE_VEL_SCALE = 0.1

SELF_LAYOUT: tuple[tuple[str, int], ...] = (
    ("root_height", 1), ("root_rot", 6), ("root_lin_vel", 3), ("root_ang_vel", 3),
    ("hinge_pos", hum.NUM_HINGES), ("hinge_vel", hum.NUM_HINGES),
    ("body_pos", NUM_JOINTS * 3), ("foot_contact", 2),
)
# "target_diff": the estimate's hinge targets (the base of the residual action) minus the
# simulated hinge angles.
OBS_LAYOUT: tuple[tuple[str, int], ...] = (
    ("sensors", NUM_INPUTS), ("diff", DIFF_DIM), ("self", sum(n for _, n in SELF_LAYOUT)),
    ("target_diff", hum.NUM_HINGES), ("height_map", MAP_DIM),
)


SELF_SLICES = layout_slices(SELF_LAYOUT)
SELF_DIM = sum(n for _, n in SELF_LAYOUT)  # 225
OBS_SLICES = layout_slices(OBS_LAYOUT)
OBS_DIM = sum(n for _, n in OBS_LAYOUT)  # 1198

_SMPL_BODY = hum.BODY_ID  # MuJoCo body id of each SMPL joint


def _foot_rows() -> tuple[slice, np.ndarray]:
    """A slice of MuJoCo bodies covering both feet (ankle + toe bodies), and for each side the
    rows of its two bodies within that slice; a slice keeps the per-substep sum cheap."""
    ids = [int(hum.BODY_ID[j]) for j in (*FOOT_JOINTS, *TOE_JOINTS)]  # L, R, L toe, R toe
    lo, hi = min(ids), max(ids) + 1
    rows = np.array([[ids[0] - lo, ids[2] - lo], [ids[1] - lo, ids[3] - lo]])
    return slice(lo, hi), rows


_FOOT_SLICE, _FOOT_ROWS = _foot_rows()
_CROSS_A = np.array([1, 2, 0])
_CROSS_B = np.array([2, 0, 1])
# Per-body blocks gathered in one go: xpos 0:3, xmat 3:12, cvel 12:18, xquat 18:22.
_BLK_POS, _BLK_MAT, _BLK_ANG, _BLK_LIN, _BLK_QUAT = (slice(0, 3), slice(3, 12), slice(12, 15),
                                                     slice(15, 18), slice(18, 22))
_BAD_QACC = int(mujoco.mjtWarning.mjWARN_BADQACC)
_BAD_QPOS = int(mujoco.mjtWarning.mjWARN_BADQPOS)
_BAD_QVEL = int(mujoco.mjtWarning.mjWARN_BADQVEL)
_BOX_SIGNS = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)],
                      dtype=np.float64)


@dataclass(frozen=True)
class BaseControl:
    """The base the policy's residual acts on. `wbc`: the whole-body inverse-dynamics QP
    (wbc.py) on a torque-actuated humanoid with rigid soles, tracking the contact-consistent
    plan (contact_plan.py). Otherwise PD targets (`HumanoidEnv.base_targets`): the estimate's
    hinge angles, plus the balance feedforward (balance.py) when `balance`, plus the velocity
    lead (kd / kp) · θ̇* when `velocity_lead`. Checkpoints store `as_dict()` as their
    "controller"."""

    balance: bool = True
    velocity_lead: bool = True
    wbc: bool = False

    def as_dict(self) -> dict[str, bool]:
        """Flat keys; "wbc" only when set, so checkpoints of the PD bases keep their config."""
        out = {"balance": self.balance, "velocity_lead": self.velocity_lead}
        if self.wbc:
            out["wbc"] = True
        return out

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> BaseControl:
        """The inverse of `as_dict`; a missing key is False (what a checkpoint saved before
        the key existed was trained with)."""
        return cls(balance=bool(d.get("balance", False)),
                   velocity_lead=bool(d.get("velocity_lead", False)),
                   wbc=bool(d.get("wbc", False)))


@dataclass(frozen=True)
class StepResult:
    """What one control step produced: the new state, and whether MuJoCo flagged the
    simulation as unstable (bad accelerations; the state is then not to be trusted)."""

    state: SimState
    unstable: bool


class HumanoidEnv:
    """One subject's humanoid on a terrain (see the module docstring)."""

    def __init__(self, height_m: float, mass_kg: float, terrain: Terrain | None = None,
                 physics_hz: int = PHYSICS_HZ, control_hz: int = CONTROL_HZ,
                 hand_contacts: bool = False, actuation: str = "position",
                 rigid_sole: bool = False) -> None:
        if not (isinstance(physics_hz, int) and isinstance(control_hz, int)
                and physics_hz > 0 and control_hz > 0 and physics_hz % control_hz == 0):
            raise ValueError(f"physics_hz={physics_hz} must be a positive integer multiple of "
                             f"control_hz={control_hz}")
        self.terrain = terrain if terrain is not None else Terrain.flat()
        self.spec = hum.HumanoidSpec(height_m, mass_kg, timestep=1.0 / physics_hz,
                                     floor=self.terrain.is_flat, hand_contacts=hand_contacts,
                                     actuation=actuation, rigid_sole=rigid_sole)
        self.model = self.terrain.compile(self.spec.mjcf())
        self.data = mujoco.MjData(self.model)
        self.physics_hz, self.control_hz = physics_hz, control_hz
        self.substeps = physics_hz // control_hz
        self.control_dt = 1.0 / control_hz
        self.contact_threshold_n = contact_threshold(mass_kg)
        self._root_body = int(_SMPL_BODY[0])
        self._foot_geoms = np.array([self.model.geom(n).id for n in hum.FOOT_GEOMS])
        self._ctrl_lo = self.model.actuator_ctrlrange[:, 0].copy()
        self._ctrl_hi = self.model.actuator_ctrlrange[:, 1].copy()
        self._torque = np.zeros(hum.NU)
        self._foot = np.zeros((_FOOT_SLICE.stop - _FOOT_SLICE.start, 3))
        # Views into MjData's buffers (fixed for its lifetime): fetching an MjData field
        # builds a new array object each time, which the per-substep loop cannot afford.
        d = self.data
        self._v_act_force = d.actuator_force
        self._v_foot_force = d.cfrc_ext[_FOOT_SLICE, 3:]
        self._v_body = (d.xpos, d.xmat, d.cvel, d.xquat)
        self._v_root_com = d.subtree_com[self._root_body]
        self._v_qpos, self._v_qvel, self._v_ctrl = d.qpos, d.qvel, d.ctrl
        self._state: SimState | None = None
        self._warn0 = 0
        self.balance = BalanceAssist(self.model, self.data, self.spec.kp)
        self._lead_ratio = self.spec.kd / self.spec.kp  # s, per actuator
        mujoco.mj_forward(self.model, self.data)
        self._finish(1)

    # -- properties --------------------------------------------------------------------------

    @property
    def height_m(self) -> float:
        return self.spec.height_m

    @property
    def mass_kg(self) -> float:
        return self.spec.mass_kg

    def _warnings(self) -> int:
        """Count of MuJoCo's divergence warnings (each also resets the data to qpos0)."""
        w = self.data.warning
        return int(w[_BAD_QACC].number + w[_BAD_QPOS].number + w[_BAD_QVEL].number)

    # -- reset -------------------------------------------------------------------------------

    def reset(self, ref: Reference | None, frame: int = 0, qpos: np.ndarray | None = None,
              qvel: np.ndarray | None = None, *, angle_noise: float = 0.0,
              vel_noise: float = 0.0, rng: np.random.Generator | None = None,
              on_floor: bool = False) -> SimState:
        """Put the humanoid in a state and return it.

        Without qpos, reference-state init at `frame` of `ref`: the truth when the reference
        has it (lifted only if a foot would be below the terrain), else the estimate (root over
        the origin, lowered or lifted so the lowest foot point touches the terrain). qpos (76,)
        and qvel (75,) given explicitly are used as they are, or with `on_floor` lowered or
        lifted like the estimate's init. `angle_noise` (rad) and
        `vel_noise` (rad/s, and m/s for the root) are standard deviations of a Gaussian
        perturbation of the hinge angles (kept in range) and of qvel, drawn from `rng`.
        The returned state's torque and foot_force are those of the forward dynamics at the
        reset state (the actuators hold the reset pose).
        """
        rsi, from_truth = qpos is None, True
        if rsi:
            if ref is None:
                raise ValueError("reset needs a reference or an explicit qpos")
            if abs(float(ref.fps) - self.control_hz) > 1e-6 * self.control_hz:
                raise ValueError(f"reference {ref.name!r} runs at {ref.fps} Hz; the env's "
                                 f"control rate is {self.control_hz} Hz")
            if ref.height_m != self.height_m or ref.mass_kg != self.mass_kg:
                raise ValueError(f"reference subject {ref.height_m} m / {ref.mass_kg} kg differs "
                                 f"from the env's {self.height_m} m / {self.mass_kg} kg")
            qpos, qvel0, from_truth = ref.init_state(frame)
            if qvel is None:
                qvel = qvel0
        qpos = np.array(qpos, dtype=np.float64)
        qvel = np.zeros(hum.NV) if qvel is None else np.array(qvel, dtype=np.float64)
        if qpos.shape != (hum.NQ,) or not np.isfinite(qpos).all():
            raise ValueError(f"qpos must be {hum.NQ} finite numbers, got shape {qpos.shape}")
        if qvel.shape != (hum.NV,) or not np.isfinite(qvel).all():
            raise ValueError(f"qvel must be {hum.NV} finite numbers, got shape {qvel.shape}")
        if angle_noise < 0 or vel_noise < 0:
            raise ValueError(f"angle_noise={angle_noise} and vel_noise={vel_noise} must be >= 0")
        if angle_noise > 0 or vel_noise > 0:
            if rng is None:
                raise ValueError("a random perturbation needs rng")
            adr = hum.QPOS_HINGE_ADR
            qpos[adr] = np.clip(qpos[adr] + rng.normal(0.0, angle_noise, hum.NUM_HINGES),
                                hum.JOINT_RANGE[:, 0], hum.JOINT_RANGE[:, 1])
            qvel += rng.normal(0.0, vel_noise, hum.NV)
        m, d = self.model, self.data
        mujoco.mj_resetData(m, d)
        d.qpos[:] = qpos
        d.qvel[:] = qvel
        d.ctrl[:] = 0.0 if self.spec.actuation == "motor" else qpos[hum.QPOS_HINGE_ADR]
        if rsi or on_floor:
            mujoco.mj_kinematics(m, d)
            clearance = self.foot_clearance()
            if on_floor or not from_truth or clearance < 0.0:
                d.qpos[2] -= clearance
        mujoco.mj_forward(m, d)
        self._warn0 = self._warnings()
        self._torque[:] = d.actuator_force
        mujoco.mj_rnePostConstraint(m, d)
        self._foot[:] = d.cfrc_ext[_FOOT_SLICE, 3:]
        self._finish(1)
        return self.sim_state()

    def foot_clearance(self) -> float:
        """Lowest height of the foot boxes' corners above the terrain (m), from the current
        kinematics (negative: penetration)."""
        d, m = self.data, self.model
        g = self._foot_geoms
        R = d.geom_xmat[g].reshape(-1, 3, 3)
        corners = d.geom_xpos[g][:, None, :] + np.einsum(
            "gij,gkj->gki", R, _BOX_SIGNS[None] * m.geom_size[g][:, None, :])
        ground = self.terrain.height_at(corners[..., :2])
        return float((corners[..., 2] - ground).min())

    # -- step --------------------------------------------------------------------------------

    def base_targets(self, ref: Reference, t: int, control: BaseControl) -> np.ndarray:
        """The targets (69,) the policy's residual is added to for the step reaching frame t:
        the estimate's hinge angles, plus the balance feedforward (balance.py) when
        `control.balance`, plus the velocity lead when `control.velocity_lead`.

        The lead (kd / kp) · θ̇*, θ̇* the estimate's causal target rate, turns the actuators'
        τ = kp (θ* − θ) − kd θ̇ into kp (θ* − θ) + kd (θ̇* − θ̇): without it the damping brakes
        every moving joint (measured, walking from reference-state init: the pelvis 0.2 m/s
        slower than the reference within 10 frames, which the policy cannot see to correct)."""
        out = ref.targets[t]
        if control.velocity_lead:
            out = out + self._lead_ratio * ref.target_rates[t]
        if control.balance:
            out = out + self.balance.offsets(ref, t, self.sim_state().foot_contact)
        return out

    def step(self, targets: np.ndarray) -> StepResult:
        """Run one control step towards hinge targets (69,) rad, actuator (SMPL hinge) order;
        targets beyond the joint ranges act as the range limits."""
        t = np.asarray(targets, dtype=np.float64)
        if t.shape != (hum.NU,):
            raise ValueError(f"targets has shape {t.shape}; expected ({hum.NU},) hinge angles")
        if not np.isfinite(t).all():
            raise ValueError("targets contains NaN or infinite values")
        m, d = self.model, self.data
        self._v_ctrl[:] = t
        torque, foot = self._torque, self._foot
        act, grf = self._v_act_force, self._v_foot_force
        torque.fill(0.0)
        foot.fill(0.0)
        for _ in range(self.substeps):
            mujoco.mj_step(m, d)
            mujoco.mj_rnePostConstraint(m, d)  # contact forces of this substep into cfrc_ext
            torque += act
            foot += grf
        self._finish(self.substeps)
        unstable = self._warnings() != self._warn0  # MuJoCo checks qpos, qvel, qacc each step
        return StepResult(self.sim_state(), unstable)

    def step_wbc(self, control: Callable[[], np.ndarray]) -> StepResult:
        """One control step under the whole-body controller (dynamics/wbc.py) of a humanoid
        with torque actuators (actuation "motor").

        `control()` is called once, between mj_step1 and mj_step2 of the first substep, so it
        reads this state's kinematics, mass matrix, bias forces and contacts. It returns the
        torques τ (69,) N·m, actuator (SMPL hinge) order, held over the substeps.
        """
        if self.spec.actuation != "motor":
            raise RuntimeError("step_wbc needs a humanoid built with actuation='motor'")
        m, d = self.model, self.data
        torque, foot = self._torque, self._foot
        act, grf = self._v_act_force, self._v_foot_force
        torque.fill(0.0)
        foot.fill(0.0)
        mujoco.mj_step1(m, d)
        tau = np.asarray(control(), dtype=np.float64)
        if tau.shape != (hum.NU,):
            raise ValueError(f"control returned shape {tau.shape}; expected ({hum.NU},) torques")
        if not np.isfinite(tau).all():
            raise ValueError("control returned non-finite torques")
        self._v_ctrl[:] = tau
        for k in range(self.substeps):
            if k:
                mujoco.mj_step(m, d)
            else:
                mujoco.mj_step2(m, d)
            mujoco.mj_rnePostConstraint(m, d)
            torque += act
            foot += grf
        self._finish(self.substeps)
        unstable = self._warnings() != self._warn0
        return StepResult(self.sim_state(), unstable)

    def _finish(self, n: int) -> None:
        """Bring positions and velocities up to the integrated state; averages over n."""
        m, d = self.model, self.data
        mujoco.mj_kinematics(m, d)
        mujoco.mj_comPos(m, d)
        mujoco.mj_comVel(m, d)
        if n > 1:
            self._torque /= n
            self._foot /= n
        self._state = None

    # -- state -------------------------------------------------------------------------------

    def sim_state(self) -> SimState:
        """The current simulated state (computed once per step)."""
        if self._state is not None:
            return self._state
        blk = np.concatenate(self._v_body, axis=1)[_SMPL_BODY]
        pos = blk[:, _BLK_POS]
        ang = blk[:, _BLK_ANG]
        r = pos - self._v_root_com
        lin = blk[:, _BLK_LIN] + (ang[:, _CROSS_A] * r[:, _CROSS_B]
                                  - ang[:, _CROSS_B] * r[:, _CROSS_A])  # + ω × r
        mat = blk[:, _BLK_MAT].reshape(NUM_JOINTS, 3, 3)
        qpos, qvel = self._v_qpos.copy(), self._v_qvel.copy()
        force = self._foot[_FOOT_ROWS].sum(axis=1)
        yaw = yaw_of(mat[0])
        root = pos[0]
        ground = 0.0 if self.terrain.is_flat else float(self.terrain.height_at(root[:2]))
        self._state = SimState(
            root_pos=root, root_quat=blk[0, _BLK_QUAT], root_lin_vel=qvel[0:3],
            root_ang_vel=ang[0], root_height=float(root[2]) - ground, body_pos=pos,
            body_quat=blk[:, _BLK_QUAT], body_mat=mat, body_lin_vel=lin, body_ang_vel=ang,
            hinge_pos=qpos[hum.QPOS_HINGE_ADR], hinge_vel=qvel[hum.QVEL_HINGE_ADR],
            torque=self._torque.copy(), foot_force=force,
            foot_contact=(force[:, 2] > self.contact_threshold_n).astype(np.float64),
            heading=yaw, heading_mat=heading_matrix(yaw), qpos=qpos, qvel=qvel,
            time=float(self.data.time))
        return self._state

    def observation(self, ref: Reference, t: int, out: np.ndarray | None = None) -> np.ndarray:
        """The policy input (OBS_DIM,) float32 for the step that reaches frame t of `ref`."""
        if not 0 <= t < ref.num_frames:
            raise ValueError(f"frame {t} is outside the reference's {ref.num_frames} frames")
        if out is None:
            out = np.empty(OBS_DIM, dtype=np.float32)
        sim = self.sim_state()
        s = OBS_SLICES
        out[s["sensors"]] = ref.sensors[t]
        state_difference(sim, ref.est_frame(t), out[s["diff"]])
        self_state(sim, out[s["self"]])
        out[s["target_diff"]] = ref.targets[t] - sim.hinge_pos
        if self.terrain.is_flat:
            out[s["height_map"]] = 0.0
        else:
            out[s["height_map"]] = height_map(self.terrain, sim.root_pos[:2], sim.heading).ravel()
        return out


def self_state(sim: SimState, out: np.ndarray | None = None) -> np.ndarray:
    """The humanoid's own state (SELF_DIM,), layout SELF_LAYOUT, heading frame."""
    if out is None:
        out = np.empty(SELF_DIM)
    H = sim.heading_mat
    vec = np.empty((NUM_JOINTS + 2, 3))
    vec[0] = sim.root_lin_vel
    vec[1] = sim.root_ang_vel
    vec[2:] = sim.body_pos - sim.body_pos[0]
    vec = vec @ H
    s = SELF_SLICES
    out[s["root_height"]] = sim.root_height
    out[s["root_rot"]] = sixd(H.T @ sim.body_mat[0])
    out[s["root_lin_vel"]] = vec[0]
    out[s["root_ang_vel"]] = vec[1]
    out[s["hinge_pos"]] = sim.hinge_pos
    out[s["hinge_vel"]] = HINGE_VEL_SCALE * sim.hinge_vel
    out[s["body_pos"]] = vec[2:].reshape(-1)
    out[s["foot_contact"]] = sim.foot_contact
    return out
