"""The one rotation module: quaternions (w, x, y, z), matrices, axis-angle, 6D, Euler XYZ.

Every function is batched over leading dimensions and accepts either numpy arrays or torch
tensors, returning the same kind. Quaternions are Hamilton, w first (MuJoCo's order).
6D is the first two columns of the rotation matrix, concatenated (Zhou et al. 2019).
Euler XYZ is intrinsic: R = Rx(a) @ Ry(b) @ Rz(c), as three MuJoCo hinges x, y, z in one body.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import torch

Array = Any  # np.ndarray | torch.Tensor

_EPS = 1e-12


def _is_torch(x: Array) -> bool:
    return isinstance(x, torch.Tensor)


def _stack(x: Array, parts: list[Array], axis: int = -1) -> Array:
    return torch.stack(parts, dim=axis) if _is_torch(x) else np.stack(parts, axis=axis)


def _sqrt(x: Array) -> Array:
    return torch.sqrt(x) if _is_torch(x) else np.sqrt(x)


def _atan2(y: Array, x: Array) -> Array:
    return torch.atan2(y, x) if _is_torch(x) else np.arctan2(y, x)


def _where(c: Array, a: Array, b: Array) -> Array:
    return torch.where(c, a, b) if _is_torch(c) else np.where(c, a, b)


def _clip(x: Array, lo: float, hi: float) -> Array:
    return torch.clamp(x, lo, hi) if _is_torch(x) else np.clip(x, lo, hi)


def _norm(x: Array, keepdims: bool = False) -> Array:
    return _sqrt((x * x).sum(-1, keepdims=keepdims) if not _is_torch(x)
                 else (x * x).sum(-1, keepdim=keepdims))


def _cross(a: Array, b: Array) -> Array:
    return torch.linalg.cross(a, b, dim=-1) if _is_torch(a) else np.cross(a, b)


def identity_quat(shape: tuple[int, ...] = (), like: Array | None = None) -> Array:
    """Identity quaternions of the given leading shape (numpy unless `like` is a tensor)."""
    q = np.zeros((*shape, 4))
    q[..., 0] = 1.0
    if like is not None and _is_torch(like):
        return torch.as_tensor(q, dtype=like.dtype, device=like.device)
    return q


def quat_normalize(q: Array) -> Array:
    """Unit quaternions, with the sign chosen so that w >= 0."""
    n = _norm(q, keepdims=True)
    q = q / (n + _EPS)
    return _where(q[..., :1] < 0, -q, q)


def quat_conj(q: Array) -> Array:
    """Conjugate (the inverse of a unit quaternion)."""
    return _stack(q, [q[..., 0], -q[..., 1], -q[..., 2], -q[..., 3]])


def quat_mul(a: Array, b: Array) -> Array:
    """Hamilton product a ⊗ b (apply b, then a)."""
    aw, ax, ay, az = a[..., 0], a[..., 1], a[..., 2], a[..., 3]
    bw, bx, by, bz = b[..., 0], b[..., 1], b[..., 2], b[..., 3]
    return _stack(a, [
        aw * bw - ax * bx - ay * by - az * bz,
        aw * bx + ax * bw + ay * bz - az * by,
        aw * by - ax * bz + ay * bw + az * bx,
        aw * bz + ax * by - ay * bx + az * bw,
    ])


def quat_apply(q: Array, v: Array) -> Array:
    """Rotate vectors v (…, 3) by unit quaternions q (…, 4)."""
    w = q[..., :1]
    u = q[..., 1:]
    t = 2.0 * _cross(u, v)
    return v + w * t + _cross(u, t)


def quat_to_matrix(q: Array) -> Array:
    """Unit quaternions → rotation matrices (…, 3, 3)."""
    w, x, y, z = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    rows = [
        _stack(q, [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)]),
        _stack(q, [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)]),
        _stack(q, [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)]),
    ]
    return _stack(q, rows, axis=-2)


def matrix_to_quat(m: Array) -> Array:
    """Rotation matrices → unit quaternions (w >= 0), numerically robust (Shepperd)."""
    m00, m11, m22 = m[..., 0, 0], m[..., 1, 1], m[..., 2, 2]
    tr = m00 + m11 + m22
    cands = [
        _stack(m, [1 + tr, m[..., 2, 1] - m[..., 1, 2], m[..., 0, 2] - m[..., 2, 0],
                   m[..., 1, 0] - m[..., 0, 1]]),
        _stack(m, [m[..., 2, 1] - m[..., 1, 2], 1 + m00 - m11 - m22,
                   m[..., 0, 1] + m[..., 1, 0], m[..., 0, 2] + m[..., 2, 0]]),
        _stack(m, [m[..., 0, 2] - m[..., 2, 0], m[..., 0, 1] + m[..., 1, 0],
                   1 - m00 + m11 - m22, m[..., 1, 2] + m[..., 2, 1]]),
        _stack(m, [m[..., 1, 0] - m[..., 0, 1], m[..., 0, 2] + m[..., 2, 0],
                   m[..., 1, 2] + m[..., 2, 1], 1 - m00 - m11 + m22]),
    ]
    keys = _stack(m, [tr, m00, m11, m22])
    q = cands[0]
    best = keys[..., 0]
    for i in range(1, 4):
        better = keys[..., i] > best
        q = _where(better[..., None], cands[i], q)
        best = _where(better, keys[..., i], best)
    return quat_normalize(q)


def axis_angle_to_quat(aa: Array) -> Array:
    """Axis-angle vectors (…, 3), angle = norm → unit quaternions."""
    angle = _norm(aa, keepdims=True)
    half = 0.5 * angle
    small = angle < 1e-6
    if _is_torch(aa):
        s = _where(small, 0.5 - angle * angle / 48.0, torch.sin(half) / (angle + _EPS))
        c = torch.cos(half)
    else:
        with np.errstate(invalid="ignore", divide="ignore"):
            s = _where(small, 0.5 - angle * angle / 48.0, np.sin(half) / (angle + _EPS))
        c = np.cos(half)
    v = aa * s
    return _stack(aa, [c[..., 0], v[..., 0], v[..., 1], v[..., 2]])


def quat_to_axis_angle(q: Array) -> Array:
    """Unit quaternions → axis-angle vectors with angle in [0, π]."""
    q = quat_normalize(q)
    sin_half = _norm(q[..., 1:], keepdims=True)
    angle = 2.0 * _atan2(sin_half, q[..., :1])
    small = sin_half < 1e-7
    scale = _where(small, 2.0 + 0 * angle, angle / (sin_half + _EPS))
    return q[..., 1:] * scale


def axis_angle_to_matrix(aa: Array) -> Array:
    """Axis-angle → rotation matrices."""
    return quat_to_matrix(axis_angle_to_quat(aa))


def matrix_to_axis_angle(m: Array) -> Array:
    """Rotation matrices → axis-angle."""
    return quat_to_axis_angle(matrix_to_quat(m))


def matrix_to_6d(m: Array) -> Array:
    """Rotation matrices → 6D (first column, then second column)."""
    return _stack(m, [m[..., 0, 0], m[..., 1, 0], m[..., 2, 0],
                      m[..., 0, 1], m[..., 1, 1], m[..., 2, 1]])


def sixd_to_matrix(d6: Array) -> Array:
    """6D → rotation matrices by Gram-Schmidt (any 6-vector maps to a valid rotation)."""
    a1, a2 = d6[..., 0:3], d6[..., 3:6]
    b1 = a1 / (_norm(a1, keepdims=True) + _EPS)
    dot = (b1 * a2).sum(-1)[..., None]
    a2p = a2 - dot * b1
    b2 = a2p / (_norm(a2p, keepdims=True) + _EPS)
    b3 = _cross(b1, b2)
    return _stack(d6, [b1, b2, b3], axis=-1)


def quat_to_6d(q: Array) -> Array:
    """Unit quaternions → 6D."""
    return matrix_to_6d(quat_to_matrix(q))


def sixd_to_quat(d6: Array) -> Array:
    """6D → unit quaternions."""
    return matrix_to_quat(sixd_to_matrix(d6))


def quat_angle(q: Array) -> Array:
    """Rotation angle of unit quaternions, radians in [0, π]."""
    w = q[..., 0]
    w = w.abs() if _is_torch(q) else np.abs(w)
    return 2.0 * _atan2(_norm(q[..., 1:]), w)


def quat_geodesic(a: Array, b: Array) -> Array:
    """Geodesic angle between two rotations, radians in [0, π]."""
    return quat_angle(quat_mul(quat_conj(a), b))


def quat_slerp(a: Array, b: Array, t: Array) -> Array:
    """Spherical interpolation between a and b at fractions t (broadcast over the last axis)."""
    dot = (a * b).sum(-1)
    b = _where((dot < 0)[..., None], -b, b)
    dot = dot.abs() if _is_torch(dot) else np.abs(dot)
    dot = _clip(dot, -1.0, 1.0)
    theta = torch.acos(dot) if _is_torch(dot) else np.arccos(dot)
    sin_t = torch.sin(theta) if _is_torch(dot) else np.sin(theta)
    t = t[..., None] if hasattr(t, "shape") and t.ndim == dot.ndim else t
    sin = torch.sin if _is_torch(dot) else np.sin
    lin = (sin_t < 1e-6)[..., None]
    wa = _where(lin, 1 - t + 0 * a, sin((1 - t) * theta[..., None]) / (sin_t[..., None] + _EPS))
    wb = _where(lin, t + 0 * b, sin(t * theta[..., None]) / (sin_t[..., None] + _EPS))
    return quat_normalize(wa * a + wb * b)


def euler_xyz_to_quat(e: Array) -> Array:
    """Intrinsic XYZ angles (…, 3) → quaternions: q = qx(a) ⊗ qy(b) ⊗ qz(c)."""
    zero = 0 * e[..., 0]
    cos = torch.cos if _is_torch(e) else np.cos
    sin = torch.sin if _is_torch(e) else np.sin
    h = 0.5 * e
    qx = _stack(e, [cos(h[..., 0]), sin(h[..., 0]), zero, zero])
    qy = _stack(e, [cos(h[..., 1]), zero, sin(h[..., 1]), zero])
    qz = _stack(e, [cos(h[..., 2]), zero, zero, sin(h[..., 2])])
    return quat_mul(quat_mul(qx, qy), qz)


def quat_to_euler_xyz(q: Array) -> Array:
    """Quaternions → intrinsic XYZ angles (a, b, c), b in [-π/2, π/2]."""
    m = quat_to_matrix(q)
    asin = torch.asin if _is_torch(q) else np.arcsin
    b = asin(_clip(m[..., 0, 2], -1.0, 1.0))
    a = _atan2(-m[..., 1, 2], m[..., 2, 2])
    c = _atan2(-m[..., 0, 1], m[..., 0, 0])
    return _stack(q, [a, b, c])


def quat_about_z(yaw: Array) -> Array:
    """Rotations by `yaw` radians about the world z axis."""
    zero = 0 * yaw
    cos = torch.cos if _is_torch(yaw) else np.cos
    sin = torch.sin if _is_torch(yaw) else np.sin
    return _stack(yaw, [cos(0.5 * yaw), zero, zero, sin(0.5 * yaw)])


def heading_angle(q: Array) -> Array:
    """Yaw of the body's forward axis (+x) projected on the ground plane, radians."""
    fwd = quat_to_matrix(q)[..., :, 0]
    return _atan2(fwd[..., 1], fwd[..., 0])


def heading_quat(q: Array) -> Array:
    """The heading-only part (rotation about z) of rotations q."""
    return quat_about_z(heading_angle(q))


def quat_from_angular_velocity(omega: Array, dt: float) -> Array:
    """Rotation accumulated by a constant angular velocity omega (rad/s) over dt."""
    return axis_angle_to_quat(omega * dt)


def angular_velocity(q: Array, fps: float) -> Array:
    """World-frame angular velocity (rad/s) from a quaternion sequence (T, …, 4), central
    differences inside, one-sided at the ends."""
    dq = quat_mul(q[1:], quat_conj(q[:-1]))
    w = quat_to_axis_angle(dq) * fps  # (T-1, …, 3) between frames
    if _is_torch(q):
        first, last = w[:1], w[-1:]
        mid = 0.5 * (w[1:] + w[:-1])
        return torch.cat([first, mid, last], dim=0)
    return np.concatenate([w[:1], 0.5 * (w[1:] + w[:-1]), w[-1:]], axis=0)


def quat_between(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """The smallest rotation (4,) taking direction a (3,) onto direction b (3,); for opposite
    directions, the half turn about an axis perpendicular to a."""
    a = np.asarray(a, dtype=float) / np.linalg.norm(a)
    b = np.asarray(b, dtype=float) / np.linalg.norm(b)
    axis = np.cross(a, b)
    s = float(np.linalg.norm(axis))
    if s < 1e-9:
        if a @ b > 0:
            return identity_quat()
        perp = np.cross(a, [1.0, 0.0, 0.0] if abs(a[0]) < 0.9 else [0.0, 1.0, 0.0])
        return axis_angle_to_quat(np.pi * perp / np.linalg.norm(perp))
    return axis_angle_to_quat(axis / s * np.arctan2(s, a @ b))
