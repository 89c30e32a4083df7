"""Writing a Motion as BVH (SMPL offsets in the rest pose, Euler channels)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from services.body import rotations as rot
from services.body.skeleton import JOINT_NAMES, NUM_JOINTS, PARENTS
from services.motion.clip import Motion

UNITS_M = {"m": 1.0, "cm": 0.01, "mm": 0.001, "inch": 0.0254}
# Mixamo-style names used by write_bvh(names="mixamo").
MIXAMO_NAMES = (
    "Hips",
    "LeftUpLeg",
    "RightUpLeg",
    "Spine",
    "LeftLeg",
    "RightLeg",
    "Spine1",
    "LeftFoot",
    "RightFoot",
    "Spine2",
    "LeftToeBase",
    "RightToeBase",
    "Neck",
    "LeftShoulder",
    "RightShoulder",
    "Head",
    "LeftArm",
    "RightArm",
    "LeftForeArm",
    "RightForeArm",
    "LeftHand",
    "RightHand",
    "LeftHandIndex1",
    "RightHandIndex1",
)


# Cyclic axis permutations P with P·Rx·Pᵀ = R_first etc., so that an order's angles are the
# XYZ angles of Pᵀ·R·P (only the cyclic orders, which keep P a proper rotation).
_CYCLIC = {
    "XYZ": np.eye(3),
    "YZX": np.array([[0.0, 0, 1], [1, 0, 0], [0, 1, 0]]),
    "ZXY": np.array([[0.0, 1, 0], [0, 0, 1], [1, 0, 0]]),
}


def euler_angles(q: np.ndarray, order: str) -> np.ndarray:
    """Intrinsic Euler angles (…, 3), radians, of quaternions q for a cyclic order ("XYZ",
    "YZX", "ZXY"): q = q_{order[0]}(a) ⊗ q_{order[1]}(b) ⊗ q_{order[2]}(c)."""
    if order not in _CYCLIC:
        raise ValueError(f"order={order!r}: only the cyclic orders {sorted(_CYCLIC)}")
    qP = rot.matrix_to_quat(_CYCLIC[order])
    return rot.quat_to_euler_xyz(rot.quat_mul(rot.quat_mul(rot.quat_conj(qP), q), qP))


def write_bvh(
    motion: Motion, path: str | Path, *, up: str = "y", units: str = "cm", names: str = "smpl"
) -> None:
    """Write a Motion as BVH: SMPL offsets in the rest pose, Euler channels ZXY (y-up) or XYZ.

    up "y" (SMPL's own axes: x left, y up, z forward) or "z" (ours); units one of UNITS_M;
    names "smpl" (our joint names) or "mixamo" (Hips, LeftUpLeg, …)."""
    if up not in ("y", "z"):
        raise ValueError(f"up={up!r} must be 'y' or 'z'")
    if units not in UNITS_M:
        raise ValueError(f"units={units!r} must be one of {sorted(UNITS_M)}")
    if names not in ("smpl", "mixamo"):
        raise ValueError(f"names={names!r} must be 'smpl' or 'mixamo'")
    label = JOINT_NAMES if names == "smpl" else MIXAMO_NAMES
    M = np.eye(3) if up == "z" else np.array([[0.0, 1, 0], [0, 0, 1], [1, 0, 0]])
    scale = 1.0 / UNITS_M[units]
    skel = motion.skeleton
    qM = rot.matrix_to_quat(M)
    local = rot.quat_mul(rot.quat_mul(qM, motion.local_quat), rot.quat_conj(qM))
    # Euler order with the body's lateral axis in the middle (gimbal lock only at ±90° pitch):
    # ZXY for y-up (lateral = x), XYZ for z-up (lateral = y).
    order_axes = "ZXY" if up == "y" else "XYZ"
    euler = np.degrees(euler_angles(local, order_axes))
    root = motion.root_pos @ M.T * scale
    lines = ["HIERARCHY"]
    kids = {j: [c for c in range(NUM_JOINTS) if PARENTS[c] == j] for j in range(NUM_JOINTS)}

    def emit(j: int, depth: int) -> None:
        pad = "  " * depth
        off = (skel.offsets[j] @ M.T * scale) if j else np.zeros(3)
        lines.append(f"{pad}{'ROOT' if j == 0 else 'JOINT'} {label[j]}")
        lines.append(f"{pad}{{")
        lines.append(f"{pad}  OFFSET {off[0]:.6f} {off[1]:.6f} {off[2]:.6f}")
        chans = " ".join(f"{a}rotation" for a in order_axes)
        if j == 0:
            lines.append(f"{pad}  CHANNELS 6 Xposition Yposition Zposition {chans}")
        else:
            lines.append(f"{pad}  CHANNELS 3 {chans}")
        for c in kids[j]:
            emit(c, depth + 1)
        if not kids[j]:
            site = (
                (
                    skel.offsets[j] * 0.5
                    if j in (22, 23)
                    else np.array([0.0, 0.0, 0.1 * skel.scale])
                    if j == 15
                    else np.array([0.05 * skel.scale, 0.0, 0.0])
                )
                @ M.T
                * scale
            )
            lines.append(f"{pad}  End Site")
            lines.append(f"{pad}  {{")
            lines.append(f"{pad}    OFFSET {site[0]:.6f} {site[1]:.6f} {site[2]:.6f}")
            lines.append(f"{pad}  }}")
        lines.append(f"{pad}}}")

    emit(0, 0)
    lines += ["MOTION", f"Frames: {motion.num_frames}", f"Frame Time: {1.0 / motion.fps:.8f}"]
    order = []

    def walk(j: int) -> None:
        order.append(j)
        for c in kids[j]:
            walk(c)

    walk(0)
    values = np.concatenate([root, euler[:, order].reshape(motion.num_frames, -1)], axis=1)
    lines += [" ".join(f"{v:.6f}" for v in row) for row in values]
    Path(path).write_text("\n".join(lines) + "\n")
