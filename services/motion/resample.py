"""Resampling motion to another frame rate: linear for positions, slerp for rotations."""

from __future__ import annotations

import numpy as np

from services.body import rotations as rot


def resample_times(n: int, src_fps: float, dst_fps: float) -> np.ndarray:
    """Sample times (s) at dst_fps covering n frames recorded at src_fps."""
    if src_fps <= 0 or dst_fps <= 0:
        raise ValueError(f"frame rates must be positive (got {src_fps} and {dst_fps})")
    if n < 1:
        raise ValueError("cannot resample an empty motion")
    duration = (n - 1) / src_fps
    return np.arange(int(np.floor(duration * dst_fps + 1e-6)) + 1) / dst_fps


def resample(
    root_pos: np.ndarray, quat: np.ndarray, src_fps: float, dst_fps: float
) -> tuple[np.ndarray, np.ndarray]:
    """root_pos (T, 3) and rotations quat (T, J, 4) at src_fps → the same at dst_fps."""
    n = root_pos.shape[0]
    if quat.shape[0] != n:
        raise ValueError(f"root_pos has {n} frames but quat has {quat.shape[0]}")
    if abs(src_fps - dst_fps) < 1e-9:
        return root_pos.copy(), quat.copy()
    t = resample_times(n, src_fps, dst_fps) * src_fps
    i0 = np.clip(np.floor(t).astype(int), 0, n - 1)
    i1 = np.minimum(i0 + 1, n - 1)
    w = t - i0
    pos = root_pos[i0] * (1.0 - w[:, None]) + root_pos[i1] * w[:, None]
    wq = np.broadcast_to(w[:, None], (w.shape[0], quat.shape[1]))
    q = rot.quat_slerp(quat[i0], quat[i1], wq)
    return pos, q
