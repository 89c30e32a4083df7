"""Segment masses and centres of mass on the SMPL tree, from de Leva (1996), male table.

Each SMPL body is the segment from its joint toward its main child. Mass fractions of the
whole body: head+neck 6.94 %, trunk 43.46 % (upper 15.96, middle 16.33, lower 11.17),
upper arm 2.71 %, forearm 1.62 %, hand 0.61 %, thigh 14.16 %, shank 4.33 %, foot 1.37 %.
"""

from __future__ import annotations

import numpy as np

from services.body import rotations as rot
from services.body.skeleton import NUM_JOINTS, Skeleton

MASS_FRACTION = np.array([
    11.17,  # pelvis: lower trunk
    14.16, 14.16,  # hips: thighs
    8.165,  # spine1: half of the middle trunk
    4.33, 4.33,  # knees: shanks
    8.165,  # spine2: half of the middle trunk
    1.03, 1.03,  # ankles: rear foot (3/4 of the foot)
    11.96,  # spine3: upper trunk less the collars
    0.34, 0.34,  # feet: toes (1/4 of the foot)
    1.50,  # neck
    2.00, 2.00,  # collars (shoulder girdle, from the upper trunk)
    5.44,  # head
    2.71, 2.71,  # shoulders: upper arms
    1.62, 1.62,  # elbows: forearms
    0.50, 0.50,  # wrists: palms
    0.11, 0.11,  # hands: fingers
]) / 100.0

# Main child of each body (the segment's distal end); -1: use DISTAL_EXTRA instead.
MAIN_CHILD = (3, 4, 5, 6, 7, 8, 9, 10, 11, 12, -1, -1, 15, 16, 17, -1, 18, 19, 20, 21, 22, 23,
              -1, -1)
# CoM position as a fraction of the way from the joint to the distal end (de Leva, adjusted).
COM_FRACTION = np.array([
    0.5, 0.41, 0.41, 0.5, 0.45, 0.45, 0.5, 0.44, 0.44, 0.5, 0.5, 0.5, 0.5, 0.5, 0.5, 0.5,
    0.58, 0.58, 0.46, 0.46, 0.5, 0.5, 0.5, 0.5,
])


def segment_masses(mass_kg: float) -> np.ndarray:
    """Mass of each of the 24 bodies (kg), summing to mass_kg."""
    return MASS_FRACTION * mass_kg


def distal_offsets(skel: Skeleton) -> np.ndarray:
    """Vector (24, 3), in each body's rest frame, from its joint to the segment's distal end."""
    out = np.zeros((NUM_JOINTS, 3))
    s = skel.scale
    for j in range(NUM_JOINTS):
        c = MAIN_CHILD[j]
        if c >= 0:
            out[j] = skel.offsets[c]
    out[10] = out[11] = np.array([0.06, 0.0, 0.0]) * s  # toes
    out[15] = np.array([0.02, 0.0, skel.height_m * 0.070])  # head top
    out[22] = skel.offsets[22] * 0.8
    out[23] = skel.offsets[23] * 0.8
    return out


def com_local(skel: Skeleton) -> np.ndarray:
    """Centre of mass of each body (24, 3) in the body's frame."""
    return distal_offsets(skel) * COM_FRACTION[:, None]


def body_com(skel: Skeleton, mass_kg: float, joint_pos: np.ndarray,
             joint_quat_global: np.ndarray) -> np.ndarray:
    """Whole-body centre of mass (…, 3) from global joint positions and rotations."""
    m = segment_masses(mass_kg)
    seg = joint_pos + rot.quat_apply(joint_quat_global, com_local(skel) + 0 * joint_pos)
    return (seg * m[:, None]).sum(-2) / m.sum()
