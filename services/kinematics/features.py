"""Network inputs and targets of KinematicsNet, in a heading frame taken from the sensors.

Everything the network sees and predicts is expressed in the frame H_t: a rotation about the
world z axis by the mean yaw of the two foot IMUs at frame t. It is computed from the current
frame alone (no integration), so the net is invariant to walking direction and the stateful
frame-by-frame API sees exactly what whole-sequence inference sees.

Inputs per frame (56 + 1): 4 orientations as H-frame rotation matrices (36), 4 free
accelerations in H (12, /10 m/s²), per insole vGRF / body weight, CoP x, y (/0.1 m), contact
(8), subject height offset (1).
Targets: LP leaves and FP joints root-relative in H divided by the skeleton scale, FA global
rotations in H as 6D, KV global velocities of the key joints in H (m/s).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from services.body import rotations as rot
from services.body.skeleton import KEY_JOINTS, LEAF_JOINTS, NUM_JOINTS, Skeleton
from services.sensors.odometry import positions
from services.signals import GRAVITY

ACC_SCALE = 10.0
COP_SCALE = 0.1
NUM_INPUTS = 36 + 12 + 8 + 1
LP_DIM = len(LEAF_JOINTS) * 3
FP_DIM = (NUM_JOINTS - 1) * 3
FA_DIM = NUM_JOINTS * 6
KV_DIM = len(KEY_JOINTS) * 3
INSOLE_SLICE = slice(48, 56)


def heading_yaw(imu_ori: np.ndarray) -> np.ndarray:
    """Yaw (T,) of the sum of the two foot segments' forward axes."""
    fwd = rot.quat_to_matrix(imu_ori[:, 2:4])[..., :, 0].sum(axis=1)
    return np.arctan2(fwd[:, 1], fwd[:, 0])


def heading_frame(imu_ori: np.ndarray) -> np.ndarray:
    """Heading quaternions (T, 4) of frame H_t."""
    return rot.quat_about_z(heading_yaw(imu_ori))


def sensor_features(imu_ori: np.ndarray, imu_acc: np.ndarray, insole_grf: np.ndarray,
                    insole_cop: np.ndarray, insole_contact: np.ndarray, mass_kg: float,
                    height_m: float, mask_insoles: bool = False) -> np.ndarray:
    """Network input (T, NUM_INPUTS) float32 from session arrays."""
    T = imu_ori.shape[0]
    hq = heading_frame(imu_ori)
    hinv = rot.quat_conj(hq)[:, None, :]
    ori = rot.quat_to_matrix(rot.quat_mul(np.broadcast_to(hinv, (T, 4, 4)), imu_ori))
    acc = rot.quat_apply(np.broadcast_to(hinv, (T, 4, 4)), imu_acc) / ACC_SCALE
    ins = np.concatenate([
        insole_grf[:, :, None] / (mass_kg * GRAVITY),
        insole_cop / COP_SCALE,
        insole_contact[:, :, None].astype(np.float64),
    ], axis=2).reshape(T, 8)
    if mask_insoles:
        ins = np.zeros_like(ins)
    height = np.full((T, 1), height_m / 1.7 - 1.0)
    x = np.concatenate([ori.reshape(T, 36), acc.reshape(T, 12), ins, height], axis=1)
    return x.astype(np.float32)


def session_features(session, mask_insoles: bool = False, chunk: int | None = None
                     ) -> np.ndarray:
    """Network input for a services.sensors.format.Session; with `chunk`, computed that many
    frames at a time (the features are per frame; this bounds the float64 temporaries)."""
    subj = session.meta.subject

    def part(k: slice) -> np.ndarray:
        return sensor_features(session.imu_ori[k], session.imu_acc[k], session.insole_grf[k],
                               session.insole_cop[k], session.insole_contact[k], subj.mass_kg,
                               subj.height_m, mask_insoles)

    T = session.num_frames
    if chunk is None or chunk >= T:
        return part(slice(None))
    x = np.empty((T, NUM_INPUTS), np.float32)
    for a in range(0, T, chunk):
        x[a : a + chunk] = part(slice(a, a + chunk))
    return x


def velocities(pos: np.ndarray, fps: float) -> np.ndarray:
    """Central-difference velocities along axis 0 (one-sided at the ends)."""
    return np.gradient(pos, 1.0 / fps, axis=0)


@dataclass
class Targets:
    """Per-stage training targets (T, dim) float32."""

    lp: np.ndarray
    fp: np.ndarray
    fa: np.ndarray
    kv: np.ndarray

    def stacked(self) -> np.ndarray:
        return np.concatenate([self.lp, self.fp, self.fa, self.kv], axis=1)


def targets_from_truth(joint_pos: np.ndarray, joint_quat_global: np.ndarray,
                       imu_ori: np.ndarray, height_m: float, fps: float) -> Targets:
    """Targets from global joint positions (T,24,3) and global rotations (T,24,4)."""
    T = joint_pos.shape[0]
    scale = Skeleton(height_m).scale
    hinv = rot.quat_conj(heading_frame(imu_ori))
    rel = joint_pos - joint_pos[:, :1]
    rel_h = rot.quat_apply(np.broadcast_to(hinv[:, None], (T, NUM_JOINTS, 4)), rel) / scale
    glob_h = rot.quat_mul(np.broadcast_to(hinv[:, None], (T, NUM_JOINTS, 4)), joint_quat_global)
    vel = velocities(joint_pos[:, list(KEY_JOINTS)], fps)
    vel_h = rot.quat_apply(np.broadcast_to(hinv[:, None], (T, len(KEY_JOINTS), 4)), vel)
    return Targets(
        lp=rel_h[:, list(LEAF_JOINTS)].reshape(T, LP_DIM).astype(np.float32),
        fp=rel_h[:, 1:].reshape(T, FP_DIM).astype(np.float32),
        fa=rot.quat_to_6d(glob_h).reshape(T, FA_DIM).astype(np.float32),
        kv=vel_h.reshape(T, KV_DIM).astype(np.float32),
    )


@dataclass
class KinematicEstimate:
    """KinematicsNet outputs in the world frame (root-relative positions, no global position).

    leaf_rel (T,5,3) and joint_rel (T,24,3): positions relative to the root, world axes, m;
    global_quat (T,24,4) and local_quat (T,24,4); key_vel (T,6,3) m/s, world axes.
    network_filled: the share of the horizontal path whose velocity is the network's alone
    (no foot odometry bounds it; None: fusion not applied); notes: about the estimate's quality.
    """

    leaf_rel: np.ndarray
    joint_rel: np.ndarray
    global_quat: np.ndarray
    local_quat: np.ndarray
    key_vel: np.ndarray
    fps: float
    network_filled: float | None = None
    notes: tuple[str, ...] = ()

    @property
    def root_vel(self) -> np.ndarray:
        return self.key_vel[:, KEY_JOINTS.index(0)]

    def integrated_root(self, start: np.ndarray) -> np.ndarray:
        """Root trajectory (T,3) from the predicted root velocity (the kinematic baseline)."""
        return start[None] + positions(self.root_vel, self.fps)


def decode(outputs: np.ndarray, imu_ori: np.ndarray, height_m: float, fps: float
           ) -> KinematicEstimate:
    """Network outputs (T, LP+FP+FA+KV) → world-frame estimate."""
    from services.body.skeleton import local_from_global

    T = outputs.shape[0]
    scale = Skeleton(height_m).scale
    hq = heading_frame(imu_ori)
    o = np.cumsum([0, LP_DIM, FP_DIM, FA_DIM, KV_DIM])
    lp = outputs[:, o[0]:o[1]].reshape(T, -1, 3).astype(np.float64) * scale
    fp = outputs[:, o[1]:o[2]].reshape(T, -1, 3).astype(np.float64) * scale
    fa = rot.sixd_to_quat(outputs[:, o[2]:o[3]].reshape(T, NUM_JOINTS, 6).astype(np.float64))
    kv = outputs[:, o[3]:o[4]].reshape(T, -1, 3).astype(np.float64)

    def to_world(v: np.ndarray) -> np.ndarray:
        return rot.quat_apply(np.broadcast_to(hq[:, None], (*v.shape[:2], 4)), v)

    joint_rel = np.concatenate([np.zeros((T, 1, 3)), to_world(fp)], axis=1)
    glob = rot.quat_mul(np.broadcast_to(hq[:, None], (T, NUM_JOINTS, 4)), fa)
    return KinematicEstimate(leaf_rel=to_world(lp), joint_rel=joint_rel, global_quat=glob,
                             local_quat=local_from_global(glob), key_vel=to_world(kv), fps=fps)
