"""The 24-joint SMPL kinematic tree in the project's z-up frame, scaled to a subject.

Rest offsets are the SMPL neutral body's parent-to-child joint offsets (betas = 0), converted
from SMPL's frame (x left, y up, z forward) to ours (x forward, y left, z up) by
(x, y, z)_SMPL → (z, x, y)_ours. The rest pose is SMPL's T-pose, facing +x.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import cached_property

import numpy as np
import torch

from services.body import rotations as rot

JOINT_NAMES: tuple[str, ...] = (
    "pelvis", "left_hip", "right_hip", "spine1", "left_knee", "right_knee", "spine2",
    "left_ankle", "right_ankle", "spine3", "left_foot", "right_foot", "neck", "left_collar",
    "right_collar", "head", "left_shoulder", "right_shoulder", "left_elbow", "right_elbow",
    "left_wrist", "right_wrist", "left_hand", "right_hand",
)
PARENTS: tuple[int, ...] = (
    -1, 0, 0, 0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 9, 9, 12, 13, 14, 16, 17, 18, 19, 20, 21,
)
NUM_JOINTS = 24
JOINT_INDEX = {name: i for i, name in enumerate(JOINT_NAMES)}

# Sensor joints in the fixed sensor order: left_wrist, right_wrist, left_foot, right_foot.
# The wrist watch sits on the forearm (the elbow joint's body), the insole on the foot
# (the ankle joint's body); their positions are taken at the named joints.
SENSOR_NAMES: tuple[str, ...] = ("left_wrist", "right_wrist", "left_foot", "right_foot")
SENSOR_SEGMENTS: tuple[int, ...] = (18, 19, 7, 8)  # body whose rotation the IMU measures
SENSOR_POINTS: tuple[int, ...] = (20, 21, 7, 8)  # joint whose position the IMU sits at
LEAF_JOINTS: tuple[int, ...] = (20, 21, 7, 8, 15)  # wrists, feet (ankles), head
KEY_JOINTS: tuple[int, ...] = (20, 21, 7, 8, 0, 15)  # 4 sensor joints, root, head
FOOT_JOINTS: tuple[int, ...] = (7, 8)  # left, right ankle (insole bodies)
TOE_JOINTS: tuple[int, ...] = (10, 11)

# SMPL neutral parent→child offsets in SMPL's own frame (m); hands from the wrist.
_SMPL_OFFSETS = np.array([
    [0.0, 0.0, 0.0],
    [0.05858135, -0.08228007, -0.01766408],
    [-0.06030973, -0.09051332, -0.01354253],
    [0.00443945, 0.12440356, -0.03838522],
    [0.04345143, -0.3864696, 0.008037],
    [-0.04325663, -0.3836879, -0.00484304],
    [0.00448844, 0.1379564, 0.02682032],
    [-0.01479033, -0.42687446, -0.03742799],
    [0.01905555, -0.42004555, -0.03456167],
    [-0.00226459, 0.0560324, 0.00285505],
    [0.04105436, -0.06028578, 0.12204242],
    [-0.03483988, -0.06210563, 0.1303233],
    [-0.01339018, 0.21163554, -0.03346758],
    [0.07170247, 0.11399969, -0.01889817],
    [-0.08295365, 0.11247235, -0.02370739],
    [0.01011321, 0.08893741, 0.05040986],
    [0.12292139, 0.04520511, -0.019046],
    [-0.11322831, 0.04685327, -0.00847207],
    [0.25533187, -0.01564904, -0.02294649],
    [-0.26012748, -0.0143693, -0.03126873],
    [0.26570928, 0.01269813, -0.00737473],
    [-0.2691084, 0.00679374, -0.00602677],
    [0.08676, -0.01063, -0.01557],
    [-0.08772, -0.01107, -0.01562],
])
REST_OFFSETS = _SMPL_OFFSETS[:, [2, 0, 1]].copy()  # (z, x, y)_SMPL → (x, y, z)_ours

# Vertical proportions (fractions of standing height, Drillis & Contini style): ankle joint
# height above the floor, and head top above the SMPL head joint.
ANKLE_HEIGHT_FRAC = 0.039
HEAD_TOP_FRAC = 0.070


def _template_height() -> float:
    pos = np.zeros((NUM_JOINTS, 3))
    for j in range(1, NUM_JOINTS):
        pos[j] = pos[PARENTS[j]] + REST_OFFSETS[j]
    span = pos[15, 2] - min(pos[7, 2], pos[8, 2])
    return float(span / (1.0 - ANKLE_HEIGHT_FRAC - HEAD_TOP_FRAC))


TEMPLATE_HEIGHT_M = _template_height()


@dataclass(frozen=True)
class Skeleton:
    """The SMPL tree scaled uniformly to a subject's standing height."""

    height_m: float = 1.70
    offsets: np.ndarray = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        if not 0.3 < self.height_m < 3.0:
            raise ValueError(f"height_m={self.height_m} is not a plausible human height")
        object.__setattr__(self, "offsets", REST_OFFSETS * self.scale)

    @property
    def scale(self) -> float:
        return self.height_m / TEMPLATE_HEIGHT_M

    @cached_property
    def rest_positions(self) -> np.ndarray:
        """Joint positions (24, 3) of the rest pose standing on the floor (z = 0)."""
        pos, _ = self.fk(rot.identity_quat((NUM_JOINTS,)), np.array([0, 0, self.rest_root_height]))
        return pos

    @property
    def ankle_height(self) -> float:
        return ANKLE_HEIGHT_FRAC * self.height_m

    @property
    def rest_root_height(self) -> float:
        """Pelvis height above the floor in the rest pose."""
        pos = np.zeros((NUM_JOINTS, 3))
        for j in range(1, NUM_JOINTS):
            pos[j] = pos[PARENTS[j]] + self.offsets[j]
        return float(self.ankle_height - min(pos[7, 2], pos[8, 2]))

    def fk(self, local_quat, root_pos):
        """Forward kinematics.

        local_quat (…, 24, 4): joint rotations relative to the parent (the root's is global);
        root_pos (…, 3). Returns global joint positions (…, 24, 3) and rotations (…, 24, 4).
        numpy in → numpy out, torch in → torch out (differentiable).
        """
        is_t = isinstance(local_quat, torch.Tensor)
        if is_t:
            offsets = torch.as_tensor(self.offsets, dtype=local_quat.dtype,
                                      device=local_quat.device)
            root_pos = torch.as_tensor(root_pos, dtype=local_quat.dtype, device=local_quat.device)
        else:
            offsets = self.offsets
        gq: list = [local_quat[..., 0, :]]
        gp: list = [root_pos + 0 * local_quat[..., 0, :3]]
        for j in range(1, NUM_JOINTS):
            p = PARENTS[j]
            gq.append(rot.quat_mul(gq[p], local_quat[..., j, :]))
            gp.append(gp[p] + rot.quat_apply(gq[p], offsets[j] + 0 * gp[p]))
        if is_t:
            return torch.stack(gp, dim=-2), torch.stack(gq, dim=-2)
        return np.stack(gp, axis=-2), np.stack(gq, axis=-2)


def local_from_global(global_quat):
    """Global joint rotations (…, 24, 4) → local rotations relative to each parent."""
    parts = [global_quat[..., 0, :]]
    for j in range(1, NUM_JOINTS):
        parts.append(rot.quat_mul(rot.quat_conj(global_quat[..., PARENTS[j], :]),
                                  global_quat[..., j, :]))
    if isinstance(global_quat, torch.Tensor):
        return torch.stack(parts, dim=-2)
    return np.stack(parts, axis=-2)


def children(j: int) -> list[int]:
    """Direct children of joint j."""
    return [c for c in range(NUM_JOINTS) if PARENTS[c] == j]


# Foot sole geometry (fractions of the 1.70 m template, scaled with the subject). The sole is a
# flat plane at z = 0 in the rest pose. Heel and ball points are in the ankle body's frame;
# the toe tip is in the toe (left_foot / right_foot) body's frame.
HEEL_BACK = 0.055  # heel behind the ankle joint, m at template scale
TOE_AHEAD = 0.055  # toe tip ahead of the SMPL foot (toe-base) joint
FOOT_HALF_WIDTH = 0.045


def sole_points(skel: Skeleton, side: int) -> dict[str, np.ndarray]:
    """Contact points of one foot (side 0 left, 1 right) in their bodies' rest frames.

    'heel' (ankle body): the back of the heel; 'ball' (ankle body): under the toe-base joint;
    'toe' (toe body): the toe tip. All lie on the sole plane (z = 0 in the rest pose).
    The insole frame has its origin under the ankle joint on the sole, x toward the toes,
    y toward the foot's lateral side (world +y for the left foot, −y for the right).
    """
    s = skel.scale
    ankle, toe = FOOT_JOINTS[side], TOE_JOINTS[side]
    rest = skel.rest_positions
    toe_rel = skel.offsets[toe]  # toe-base joint relative to the ankle
    return {
        "heel": np.array([-HEEL_BACK * s, 0.0, -rest[ankle, 2]]),
        "ball": np.array([toe_rel[0], toe_rel[1], -rest[ankle, 2]]),
        "toe": np.array([TOE_AHEAD * s, 0.0, -rest[toe, 2]]),
    }
