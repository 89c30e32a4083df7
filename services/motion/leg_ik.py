"""Analytic leg inverse kinematics on the SMPL leg's real (not quite vertical) offsets.

The knee is a hinge about its body's y axis (flexion positive: the shank swings back). For an
ankle target the knee angle follows from the hip–ankle distance; the hip's three rotations then
carry the thigh+shank vector onto the target direction with the knee axis as close as possible
to a requested axis (the foot's lateral axis). The ankle takes whatever rotation makes the foot
match its target orientation exactly, so the feet land where the footstep plan puts them.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from services.body import rotations as rot
from services.body.skeleton import Skeleton

HIP = (1, 2)
KNEE = (4, 5)
ANKLE = (7, 8)
TOE = (10, 11)


@dataclass(frozen=True)
class LegGeometry:
    """One leg's rest offsets and the constants of |thigh + R_y(κ) shank|."""

    hip: np.ndarray  # hip joint relative to the pelvis, pelvis frame
    thigh: np.ndarray  # knee relative to the hip, hip frame
    shank: np.ndarray  # ankle relative to the knee, knee frame
    base: float  # |a|² + |b|² + 2 a_y b_y
    rho: float  # amplitude of the κ-dependent part
    straight: float  # κ at which the leg is fully extended (slightly negative for SMPL)

    def length(self, knee: np.ndarray | float) -> np.ndarray:
        """Hip–ankle distance at knee flexion κ (rad)."""
        c = self.base + 2.0 * self.rho * np.cos(np.asarray(knee) - self.straight)
        return np.sqrt(np.maximum(c, 0.0))

    @property
    def max_length(self) -> float:
        return float(self.length(self.straight))

    def knee_for_length(self, d: np.ndarray) -> np.ndarray:
        """Knee flexion κ >= `straight` giving hip–ankle distance d (clamped to the reachable)."""
        c = (np.asarray(d) ** 2 - self.base) / (2.0 * self.rho)
        return self.straight + np.arccos(np.clip(c, -1.0, 1.0))


def leg_geometry(skel: Skeleton, side: int) -> LegGeometry:
    """Leg geometry of side 0 (left) or 1 (right) of a skeleton."""
    a = skel.offsets[KNEE[side]]
    b = skel.offsets[ANKLE[side]]
    A = a[0] * b[0] + a[2] * b[2]
    B = a[0] * b[2] - a[2] * b[0]
    return LegGeometry(
        hip=skel.offsets[HIP[side]].copy(),
        thigh=a.copy(),
        shank=b.copy(),
        base=float(a @ a + b @ b + 2.0 * a[1] * b[1]),
        rho=float(np.hypot(A, B)),
        straight=float(np.arctan2(B, A)),
    )


def quat_y(angle: np.ndarray) -> np.ndarray:
    """Rotations by `angle` about the y axis, (…, 4)."""
    half = 0.5 * np.asarray(angle, dtype=float)
    z = np.zeros_like(half)
    return np.stack([np.cos(half), z, np.sin(half), z], axis=-1)


def _unit(v: np.ndarray) -> np.ndarray:
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


def _frame(first: np.ndarray, hint: np.ndarray) -> np.ndarray:
    """Right-handed orthonormal frames (…, 3, 3) with columns first, hint ⟂ first, their cross."""
    f1 = _unit(first)
    f2 = _unit(hint - (hint * f1).sum(-1, keepdims=True) * f1)
    return np.stack([f1, f2, np.cross(f1, f2)], axis=-1)


def solve_leg(
    geo: LegGeometry,
    pelvis_pos: np.ndarray,
    pelvis_quat: np.ndarray,
    ankle_target: np.ndarray,
    foot_quat: np.ndarray,
    knee_axis: np.ndarray,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Local rotations (hip, knee, ankle) (N, 4) and knee angle (N,) putting the ankle joint at
    ankle_target (N, 3) with the ankle body's global rotation foot_quat (N, 4).

    knee_axis (N, 3): world direction the knee hinge axis should point along (lateral, +y side
    of the leg's plane). Targets beyond reach leave the leg straight toward them."""
    hip_pos = pelvis_pos + rot.quat_apply(pelvis_quat, np.broadcast_to(geo.hip, pelvis_pos.shape))
    u = ankle_target - hip_pos
    d = np.linalg.norm(u, axis=-1)
    knee = geo.knee_for_length(d)
    c, s = np.cos(knee), np.sin(knee)
    b = geo.shank
    shank = np.stack([b[0] * c + b[2] * s, np.full_like(c, b[1]), -b[0] * s + b[2] * c], axis=-1)
    v = geo.thigh + shank  # hip → ankle in the hip body's frame
    local = _frame(v, np.broadcast_to(np.array([0.0, 1.0, 0.0]), v.shape))
    world = _frame(u, knee_axis)
    hip_global = rot.matrix_to_quat(world @ np.swapaxes(local, -1, -2))
    knee_local = quat_y(knee)
    hip_local = rot.quat_mul(rot.quat_conj(pelvis_quat), hip_global)
    shank_global = rot.quat_mul(hip_global, knee_local)
    ankle_local = rot.quat_normalize(rot.quat_mul(rot.quat_conj(shank_global), foot_quat))
    return hip_local, knee_local, ankle_local, knee
