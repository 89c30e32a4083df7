"""The state difference D_t (DESIGN §1): the estimate minus the simulated humanoid, in the
simulated humanoid's heading frame, and `SimState`, the simulated side of it.

The heading frame H is the rotation about world z by the yaw of the simulated root's forward
axis (`rotations.heading_angle`); a world vector v reads Hᵀ v in it. D_t is, in order
(`DIFF_LAYOUT`, `DIFF_SLICES`, `DIFF_DIM` = 222):

  rot_diff       4 × 6  sensor segments (skeleton.SENSOR_SEGMENTS): 6D of Hᵀ (R_est R_simᵀ) H
                        minus the 6D of the identity (so that equal rotations give zeros)
  ang_vel_diff   4 × 3  Hᵀ (ω_est − ω_sim) of the sensor segments, rad/s
  est_sensor_rot 4 × 6  6D of the estimated sensor-segment rotations Hᵀ R_est
  key_vel_diff   6 × 3  Hᵀ (v_est − v_sim) of the key joints (skeleton.KEY_JOINTS), m/s
  pos_diff      24 × 3  Hᵀ ((p_est − p_est,root) − (p_sim − p_sim,root)), all 24 joints, m
  est_rel_pos   24 × 3  Hᵀ (p_est − p_est,root), m

Each block is row-major (segment, then component). Every block but the two `est_*` ones is
zero when the simulated state equals the estimate, and D_t is unchanged by a yaw rotation and a
translation applied to both.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from services.body import rotations as rot
from services.body.skeleton import KEY_JOINTS, NUM_JOINTS, SENSOR_SEGMENTS
from services.dynamics.reference import EstFrame

SENSOR_SEG = np.array(SENSOR_SEGMENTS)
KEY = np.array(KEY_JOINTS)
NUM_SENSORS = len(SENSOR_SEGMENTS)
NUM_KEY = len(KEY_JOINTS)

DIFF_LAYOUT: tuple[tuple[str, int], ...] = (
    ("rot_diff", NUM_SENSORS * 6),
    ("ang_vel_diff", NUM_SENSORS * 3),
    ("est_sensor_rot", NUM_SENSORS * 6),
    ("key_vel_diff", NUM_KEY * 3),
    ("pos_diff", NUM_JOINTS * 3),
    ("est_rel_pos", NUM_JOINTS * 3),
)


def layout_slices(layout: tuple[tuple[str, int], ...]) -> dict[str, slice]:
    """{name: slice} of consecutive named blocks of the given sizes."""
    out, start = {}, 0
    for name, size in layout:
        out[name] = slice(start, start + size)
        start += size
    return out


DIFF_SLICES: dict[str, slice] = layout_slices(DIFF_LAYOUT)
DIFF_DIM = sum(size for _, size in DIFF_LAYOUT)  # 222
_IDENTITY_6D = np.tile(rot.matrix_to_6d(np.eye(3)), NUM_SENSORS)
# Rows of the stacked vectors state_difference turns into the heading frame at once.
_V_ANG = slice(0, NUM_SENSORS)
_V_KEY = slice(_V_ANG.stop, _V_ANG.stop + NUM_KEY)
_V_EST = slice(_V_KEY.stop, _V_KEY.stop + NUM_JOINTS)
_V_SIM = slice(_V_EST.stop, _V_EST.stop + NUM_JOINTS)
_V_ROWS = _V_SIM.stop


@dataclass(slots=True)
class SimState:
    """The simulated humanoid at one instant; world frame, SMPL joint order.

    root_pos (3,), root_quat (4,) w,x,y,z, root_lin_vel (3,), root_ang_vel (3,) (world frame);
    root_height: pelvis height above the terrain under it (m); body_pos (24, 3) joint positions,
    body_quat (24, 4), body_mat (24, 3, 3) rotations, body_lin_vel (24, 3) velocities of the
    joint points, body_ang_vel (24, 3); hinge_pos (69,), hinge_vel (69,) in actuator (SMPL)
    order; torque (69,) actuator torques, N·m, mean over the last control step; foot_force
    (2, 3) force of the ground on each foot (ankle + toe bodies), N, world frame, mean over the
    last control step; foot_contact (2,) 0/1; heading (yaw of the root, rad) and heading_mat
    (3, 3) its rotation; qpos (76,), qvel (75,) the raw MuJoCo state; time (s).
    Arrays may be views of one another; treat a SimState as read-only.
    """

    root_pos: np.ndarray
    root_quat: np.ndarray
    root_lin_vel: np.ndarray
    root_ang_vel: np.ndarray
    root_height: float
    body_pos: np.ndarray
    body_quat: np.ndarray
    body_mat: np.ndarray
    body_lin_vel: np.ndarray
    body_ang_vel: np.ndarray
    hinge_pos: np.ndarray
    hinge_vel: np.ndarray
    torque: np.ndarray
    foot_force: np.ndarray
    foot_contact: np.ndarray
    heading: float
    heading_mat: np.ndarray
    qpos: np.ndarray
    qvel: np.ndarray
    time: float = 0.0

    def amp_inputs(self) -> dict[str, np.ndarray]:
        """Keyword arguments of `amp.frame_features` for this state."""
        return {"root_pos": self.root_pos, "root_quat": self.root_quat,
                "root_lin_vel": self.root_lin_vel, "root_ang_vel": self.root_ang_vel,
                "hinge_pos": self.hinge_pos, "hinge_vel": self.hinge_vel,
                "body_pos": self.body_pos}


def heading_matrix(yaw: float) -> np.ndarray:
    """Rotation matrix (3, 3) about world z by `yaw` (= rotations.quat_about_z as a matrix)."""
    c, s = math.cos(yaw), math.sin(yaw)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def yaw_of(mat: np.ndarray) -> float:
    """Heading (rad) of a rotation matrix (3, 3): the yaw of its forward (+x) axis, as
    rotations.heading_angle."""
    return math.atan2(float(mat[1, 0]), float(mat[0, 0]))


def sixd(mat: np.ndarray) -> np.ndarray:
    """rotations.matrix_to_6d (first column, then second) by slicing: (…, 3, 3) → (…, 6).

    The hot path of every control step; equal to rotations.matrix_to_6d (tested).
    """
    return mat[..., :, :2].swapaxes(-1, -2).reshape(*mat.shape[:-2], 6)


def state_difference(sim: SimState, est: EstFrame, out: np.ndarray | None = None) -> np.ndarray:
    """D_t (DIFF_DIM,) of the simulated state against the estimate; layout in the module doc.

    `out`, when given, is a float array (DIFF_DIM,) written in place and returned. The vector
    blocks go to the heading frame in one matrix product and the rotation blocks in one batch
    (a control step's budget is a few hundred microseconds).
    """
    if out is None:
        out = np.empty(DIFF_DIM)
    elif out.shape != (DIFF_DIM,):
        raise ValueError(f"out has shape {out.shape}; expected ({DIFF_DIM},)")
    H = sim.heading_mat  # world ← heading; a row vector v goes to the heading frame as v @ H
    rots = np.empty((2 * NUM_SENSORS, 3, 3))
    est_h = np.matmul(H.T, est.sensor_mat, out=rots[NUM_SENSORS:])  # Hᵀ R_est
    np.matmul(est_h, sim.body_mat[SENSOR_SEG].transpose(0, 2, 1) @ H, out=rots[:NUM_SENSORS])
    six = sixd(rots)
    vec = np.empty((_V_ROWS, 3))
    vec[_V_ANG] = est.sensor_ang_vel - sim.body_ang_vel[SENSOR_SEG]
    vec[_V_KEY] = est.key_vel - sim.body_lin_vel[KEY]
    vec[_V_EST] = est.joint_rel - est.joint_rel[0]
    vec[_V_SIM] = sim.body_pos - sim.body_pos[0]
    vec = vec @ H
    s = DIFF_SLICES
    out[s["rot_diff"]] = six[:NUM_SENSORS].reshape(-1) - _IDENTITY_6D
    out[s["ang_vel_diff"]] = vec[_V_ANG].reshape(-1)
    out[s["est_sensor_rot"]] = six[NUM_SENSORS:].reshape(-1)
    out[s["key_vel_diff"]] = vec[_V_KEY].reshape(-1)
    out[s["pos_diff"]] = (vec[_V_EST] - vec[_V_SIM]).reshape(-1)
    out[s["est_rel_pos"]] = vec[_V_EST].reshape(-1)
    return out
