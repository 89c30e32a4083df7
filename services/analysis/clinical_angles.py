"""Joint angles and joint moments in clinical conventions, from SMPL segment rotations.

Every SMPL body's frame is, in the rest pose, the world's: x anterior, y to the subject's left,
z up. A joint's angles are a Cardan decomposition of the distal segment's rotation relative to
the proximal one (for the pelvis: relative to the progression frame, a rotation about z by the
walking direction), in the sequence of Grood & Suntay (1983) and the ISB recommendations:

    R = Ry(a) · Rx(b) · Rz(c)      (intrinsic Y-X-Z: flexion, ab/adduction, axial rotation)

a about the proximal medio-lateral axis, b about the floating antero-posterior axis, c about the
distal long axis. The signs are then set per side so that the numbers read as in a clinical
report (Plug-in Gait style), for the left and the right side alike:

* pelvis: anterior tilt +, obliquity + when this side is up, rotation + when this side is
  forward;
* hip: flexion +, adduction +, internal rotation +;
* knee: flexion +, adduction (varus) +, internal rotation +;
* ankle: dorsiflexion +, inversion +, internal rotation (foot adduction) +.

Joint moments are the internal moments the simulated actuators apply to the distal segment,
expressed in the distal segment's frame, divided by body mass (N·m/kg): hip extensor +,
abductor +, internal rotator +; knee extensor +, abductor +, internal rotator +; ankle
plantarflexor +, everter +, internal rotator +.
"""

from __future__ import annotations

import numpy as np

from services.body import rotations as rot
from services.body.skeleton import JOINT_INDEX, NUM_JOINTS

SIDES = ("left", "right")
JOINTS = ("hip", "knee", "ankle")
ANGLE_COMPONENTS: dict[str, tuple[str, str, str]] = {
    "pelvis": ("tilt", "obliquity", "rotation"),
    "hip": ("flexion", "adduction", "rotation"),
    "knee": ("flexion", "adduction", "rotation"),
    "ankle": ("dorsiflexion", "inversion", "rotation"),
}
MOMENT_COMPONENTS: dict[str, tuple[str, str, str]] = {
    "hip": ("extension", "abduction", "rotation"),
    "knee": ("extension", "abduction", "rotation"),
    "ankle": ("plantarflexion", "eversion", "rotation"),
}
EULER_SEQUENCE = "YXZ"
CONVENTIONS = {
    "euler_sequence": "intrinsic Y-X-Z (Grood & Suntay / ISB): flexion about the proximal "
    "medio-lateral axis, ab/adduction about the floating antero-posterior axis, rotation "
    "about the distal long axis; pelvis relative to the progression frame",
    "pelvis": "anterior tilt +, obliquity + this side up, rotation + this side forward",
    "hip": "flexion +, adduction +, internal rotation +",
    "knee": "flexion +, adduction (varus) +, internal rotation +",
    "ankle": "dorsiflexion +, inversion +, internal rotation +",
    "moments": "internal moments on the distal segment in its own frame, N·m/kg: hip/knee "
    "extensor +, ankle plantarflexor +, hip/knee abductor +, ankle everter +, internal "
    "rotator +",
}

# SMPL body of the distal segment of each joint, per side.
JOINT_BODY = {
    (joint, side): JOINT_INDEX[f"{side}_{joint}"] for joint in JOINTS for side in SIDES
}
# Sign of (a, b, c) of the Y-X-Z decomposition giving the clinical angle, per joint and side.
_ANGLE_SIGN = {
    "pelvis": ((1, 1, -1), (1, -1, 1)),
    "hip": ((-1, -1, -1), (-1, 1, 1)),
    "knee": ((1, -1, -1), (1, 1, 1)),
    "ankle": ((-1, -1, -1), (-1, 1, 1)),
}
# Sign of the (x, y, z) moment components in the distal frame, as (sagittal, frontal,
# transverse) clinical components, per joint and side.
_MOMENT_AXES = (1, 0, 2)
_MOMENT_SIGN = {
    "hip": ((1, 1, -1), (1, -1, 1)),
    "knee": ((-1, 1, -1), (-1, -1, 1)),
    "ankle": ((1, 1, -1), (1, -1, 1)),
}
# Y-X-Z of R equals X-Y-Z of Pᵀ·R·P (negating the last angle) for this proper rotation P, which
# swaps x and y and flips z: P·Rx·Pᵀ = Ry, P·Ry·Pᵀ = Rx, P·Rz(c)·Pᵀ = Rz(−c).
_SWAP_XY = rot.matrix_to_quat(np.array([[0.0, 1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, -1.0]]))


def cardan_yxz(q: np.ndarray) -> np.ndarray:
    """Angles (…, 3) = (a, b, c), radians, with q = qy(a) ⊗ qx(b) ⊗ qz(c); b in [-π/2, π/2]."""
    q = np.asarray(q, dtype=np.float64)
    if q.shape[-1] != 4:
        raise ValueError(f"quaternions have shape {q.shape}; expected (…, 4) w, x, y, z")
    p = np.broadcast_to(_SWAP_XY, q.shape)
    e = rot.quat_to_euler_xyz(rot.quat_mul(rot.quat_mul(rot.quat_conj(p), q), p))
    return e * np.array([1.0, 1.0, -1.0])


def yxz_to_quat(angles: np.ndarray) -> np.ndarray:
    """Inverse of `cardan_yxz`: qy(a) ⊗ qx(b) ⊗ qz(c)."""
    e = np.asarray(angles, dtype=np.float64) * np.array([1.0, 1.0, -1.0])
    p = np.broadcast_to(_SWAP_XY, (*e.shape[:-1], 4))
    return rot.quat_mul(rot.quat_mul(p, rot.euler_xyz_to_quat(e)), rot.quat_conj(p))


def _check_local(local_quat: np.ndarray) -> np.ndarray:
    """The rotations as an array, dtype kept: the joints used are converted to float64 where
    they are used (a long session's whole float64 copy would be hundreds of MB)."""
    q = np.asarray(local_quat)
    if q.ndim != 3 or q.shape[1:] != (NUM_JOINTS, 4):
        raise ValueError(f"joint_quat has shape {q.shape}; expected (T, {NUM_JOINTS}, 4)")
    return q


def joint_angles(local_quat: np.ndarray) -> dict[str, dict[str, np.ndarray]]:
    """Hip, knee and ankle angles, degrees: {joint: {side: (T, 3)}} in ANGLE_COMPONENTS order.

    local_quat (T, 24, 4): SMPL rotations relative to each parent (hip: thigh in pelvis; knee:
    shank in thigh; ankle: foot in shank).
    """
    q = _check_local(local_quat)
    out: dict[str, dict[str, np.ndarray]] = {}
    for joint in JOINTS:
        out[joint] = {}
        for s, side in enumerate(SIDES):
            abc = np.degrees(cardan_yxz(q[:, JOINT_BODY[(joint, side)]]))
            out[joint][side] = abc * np.array(_ANGLE_SIGN[joint][s], dtype=float)
    return out


def pelvis_angles(pelvis_quat: np.ndarray, heading: np.ndarray) -> dict[str, np.ndarray]:
    """Pelvis tilt, obliquity and rotation, degrees, {side: (T, 3)}, relative to the
    progression frame: a rotation about z by `heading` (T,) radians (the walking direction)."""
    q = np.asarray(pelvis_quat, dtype=np.float64)
    h = np.asarray(heading, dtype=np.float64)
    if q.ndim != 2 or q.shape[1] != 4 or h.shape != (q.shape[0],):
        raise ValueError(f"pelvis_quat {q.shape} and heading {h.shape}: expected (T, 4), (T,)")
    rel = rot.quat_mul(rot.quat_conj(rot.quat_about_z(h)), q)
    abc = np.degrees(cardan_yxz(rel))
    return {side: abc * np.array(_ANGLE_SIGN["pelvis"][s], dtype=float)
            for s, side in enumerate(SIDES)}


GIMBAL_RCOND = 0.05  # hinge-axis sets closer than this to singular (y within ~6° of ±90°)


def hinge_axes(local_quat: np.ndarray) -> np.ndarray:
    """Axes (…, 3, 3) of a body's x, y, z hinges (columns), in the parent frame.

    The humanoid's hinges compose as Rx(α)·Ry(β)·Rz(γ): x is the parent's x axis, y is turned
    by the x hinge, z by the x and y hinges.
    """
    a, b, _ = np.moveaxis(rot.quat_to_euler_xyz(local_quat), -1, 0)
    zero = np.zeros_like(a)
    ex = np.stack([np.ones_like(a), zero, zero], axis=-1)
    ey = np.stack([zero, np.cos(a), np.sin(a)], axis=-1)
    ez = np.stack([np.sin(b), -np.sin(a) * np.cos(b), np.cos(a) * np.cos(b)], axis=-1)
    return np.stack([ex, ey, ez], axis=-1)


def moment_vectors(torque: np.ndarray, local_quat: np.ndarray,
                   joints: list[int] | None = None) -> np.ndarray:
    """Joint moment vectors (T, 23, 3), N·m, in each distal body's frame, from the hinge
    torques (T, 23, 3) of joints 1…23 (x, y, z hinges): τ_k = M · axis_k. With `joints`
    (SMPL indices 1…23), those joints' only (T, len(joints), 3), in that order."""
    tau = np.asarray(torque)
    q = _check_local(local_quat)
    if tau.shape != (q.shape[0], NUM_JOINTS - 1, 3):
        raise ValueError(f"torque has shape {tau.shape}; expected ({q.shape[0]}, "
                         f"{NUM_JOINTS - 1}, 3) hinge torques of joints 1…23")
    rows = list(range(1, NUM_JOINTS)) if joints is None else list(joints)
    if any(not 1 <= j < NUM_JOINTS for j in rows):
        raise ValueError(f"joints {rows} must be SMPL indices 1…{NUM_JOINTS - 1}")
    local = np.asarray(q[:, rows], dtype=np.float64)
    tau = np.asarray(tau[:, [j - 1 for j in rows]], dtype=np.float64)
    axes = hinge_axes(local)  # (T, n, 3, 3), columns = axes in the parent frame
    # the least-norm moment: the x and z axes line up as the y hinge nears ±90° (a knee bent
    # to a right angle), where inverting them exactly turns any torque into 10¹² N·m
    m_parent = (np.linalg.pinv(np.swapaxes(axes, -1, -2), rcond=GIMBAL_RCOND)
                @ tau[..., None])[..., 0]
    return rot.quat_apply(rot.quat_conj(local), m_parent)


def joint_moments(torque: np.ndarray, local_quat: np.ndarray,
                  mass_kg: float) -> dict[str, dict[str, np.ndarray]]:
    """Hip, knee and ankle moments, N·m/kg: {joint: {side: (T, 3)}} in MOMENT_COMPONENTS
    order (sagittal, frontal, transverse)."""
    if not mass_kg > 0:
        raise ValueError(f"mass_kg={mass_kg} must be positive for moments per kg")
    out: dict[str, dict[str, np.ndarray]] = {}
    for joint in JOINTS:
        out[joint] = {}
        for s, side in enumerate(SIDES):
            # one joint at a time (a long session's 23 at once would be hundreds of MB)
            v = moment_vectors(torque, local_quat, [JOINT_BODY[(joint, side)]])[:, 0]
            v = v[:, list(_MOMENT_AXES)]
            out[joint][side] = v * np.array(_MOMENT_SIGN[joint][s], dtype=float) / mass_kg
    return out
