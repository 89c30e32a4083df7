"""Spine, head and arms for the procedural generator.

The trunk counter-rotates against the pelvis (the thorax turns about 60 % as far the other
way), stays upright against pelvic obliquity and tilt, and leans by the lean channels; the
spine's three joints share each rotation. The head keeps level and faces the path heading,
looking slightly down. The arms hang DOWN from SMPL's T-pose (shoulders lowered by the collars,
upper arms rotated ≈ 82° down, slightly abducted), swing in the sagittal plane by the keyed
shoulder flexion and flex the elbows more as the arm swings forward.
"""

from __future__ import annotations

import numpy as np

from services.body import rotations as rot
from services.body.skeleton import JOINT_INDEX, NUM_JOINTS

SPINE = (JOINT_INDEX["spine1"], JOINT_INDEX["spine2"], JOINT_INDEX["spine3"])
SPINE_SHARE = (0.35, 0.35, 0.30)
COUNTER_ROTATION = 1.6  # thorax rotation relative to the pelvis, per unit pelvis rotation
HEAD_PITCH = np.radians(6.0)  # looking slightly down
COLLAR_DROP = np.radians(8.0)
ARM_DOWN = np.radians(82.0)  # from horizontal (T-pose) toward the sides
ELBOW_BASE = np.radians(14.0)
ELBOW_GAIN_FWD, ELBOW_GAIN_ABS = 0.6, 0.1


def _about(axis: int, angle: np.ndarray) -> np.ndarray:
    aa = np.zeros((*np.shape(angle), 3))
    aa[..., axis] = angle
    return rot.axis_angle_to_quat(aa)


def upper_body(
    local: np.ndarray, pelvis_quat: np.ndarray, heading: np.ndarray, ch: dict[str, np.ndarray]
) -> None:
    """Fill the spine, neck, head, collar, arm and hand rotations of local (N, 24, 4) in place."""
    if local.shape[1:] != (NUM_JOINTS, 4):
        raise ValueError(f"local has shape {local.shape}; expected (N, {NUM_JOINTS}, 4)")
    total = np.stack(
        [ch["side_lean"] - ch["roll"], ch["lean"] - ch["tilt"], -COUNTER_ROTATION * ch["rot"]],
        axis=-1,
    )
    g = pelvis_quat
    for j, share in zip(SPINE, SPINE_SHARE, strict=True):
        local[:, j] = rot.axis_angle_to_quat(share * total)
        g = rot.quat_mul(g, local[:, j])
    thorax = g
    want = rot.quat_mul(rot.quat_about_z(heading), _about(1, np.full(heading.shape, HEAD_PITCH)))
    half = rot.axis_angle_to_quat(
        0.5 * rot.quat_to_axis_angle(rot.quat_mul(rot.quat_conj(thorax), want))
    )
    local[:, JOINT_INDEX["neck"]] = half
    local[:, JOINT_INDEX["head"]] = half
    n = heading.shape[0]
    for side, name in ((1.0, "left"), (-1.0, "right")):
        collar = _about(0, np.full(n, -side * COLLAR_DROP))
        flex = ch["arm_l" if side > 0 else "arm_r"]
        arm = rot.quat_mul(_about(1, -flex), _about(0, np.full(n, -side * ARM_DOWN)))
        elbow = ELBOW_BASE + ELBOW_GAIN_FWD * np.maximum(flex, 0.0) + ELBOW_GAIN_ABS * np.abs(flex)
        local[:, JOINT_INDEX[f"{name}_collar"]] = collar
        local[:, JOINT_INDEX[f"{name}_shoulder"]] = rot.quat_mul(rot.quat_conj(collar), arm)
        local[:, JOINT_INDEX[f"{name}_elbow"]] = _about(2, -side * elbow)
        local[:, JOINT_INDEX[f"{name}_wrist"]] = rot.identity_quat((n,))
        local[:, JOINT_INDEX[f"{name}_hand"]] = rot.identity_quat((n,))
