"""Accuracy metrics of a reconstructed motion against the truth (DESIGN §1, §6).

All take world-frame arrays at one frame rate; lower is better. Positions in metres in,
the named unit out.
"""

from __future__ import annotations

import numpy as np

from services.body import rotations as rot
from services.motion.soles import contact_point_steps
from services.signals import GRAVITY, lowpass


def align_xy(pred_root: np.ndarray, truth_root: np.ndarray) -> np.ndarray:
    """The xy offset that puts the prediction on the truth at the first frame."""
    off = np.zeros(3)
    off[:2] = truth_root[0, :2] - pred_root[0, :2]
    return off


def mpjpe_mm(pred: np.ndarray, truth: np.ndarray) -> float:
    """Mean per-joint position error (…, J, 3), mm."""
    return float(1000 * np.linalg.norm(pred - truth, axis=-1).mean())


def procrustes_align(pred: np.ndarray, truth: np.ndarray) -> np.ndarray:
    """Per-frame similarity alignment (rotation, scale, translation) of pred (T, J, 3) to truth."""
    mp, mt = pred.mean(axis=1, keepdims=True), truth.mean(axis=1, keepdims=True)
    p, t = pred - mp, truth - mt
    cov = np.einsum("tji,tjk->tik", p, t)
    u, s, vt = np.linalg.svd(cov)
    d = np.sign(np.linalg.det(np.einsum("tij,tjk->tik", u, vt)))
    s[:, -1] *= d
    u[:, :, -1] *= d[:, None]
    r = np.einsum("tij,tjk->tik", u, vt)  # p @ r ≈ t
    scale = s.sum(-1) / (p ** 2).sum(axis=(1, 2)).clip(1e-12)
    return scale[:, None, None] * np.einsum("tji,tik->tjk", p, r) + mt


def pa_mpjpe_mm(pred: np.ndarray, truth: np.ndarray) -> float:
    return mpjpe_mm(procrustes_align(pred, truth), truth)


def mpjre_deg(pred_global_quat: np.ndarray, truth_global_quat: np.ndarray) -> float:
    """Mean geodesic error of the global joint rotations, degrees."""
    return float(np.degrees(rot.quat_geodesic(pred_global_quat, truth_global_quat)).mean())


def foot_penetration_mm(soles: np.ndarray) -> float:
    """Mean depth of the feet's lowest points below the floor (z = 0), mm."""
    low = soles[..., 2].min(axis=2)
    return float(1000 * np.clip(-low, 0, None).mean())


def foot_sliding_mm(soles: np.ndarray, foot_pos: np.ndarray, contact: np.ndarray) -> float:
    """Mean horizontal motion of each foot's contact point (motion.soles: the lowest sole
    point, the point chosen at the earlier frame) from frame to frame while the truth has the
    foot in contact on both frames, mm per frame. soles (T, 2, 3, 3) from soles.sole_world,
    foot_pos (T, 2, 3) the ankle joints, contact (T, 2). A foot rolling over its heel or toes
    does not slide (taking each frame's lowest point instead scored the truth itself at
    60-90 mm per frame, the heel-to-ball jumps)."""
    steps = contact_point_steps(soles, foot_pos)
    both = (contact[1:] > 0.5) & (contact[:-1] > 0.5)
    return float(1000 * steps[both].mean()) if both.any() else float("nan")


def jitter(joint_pos: np.ndarray, fps: float) -> float:
    """Mean magnitude of joint jerk, in 10² m/s³ (the sparse-IMU literature's unit)."""
    jerk = np.diff(joint_pos, n=3, axis=0) * fps ** 3
    return float(np.linalg.norm(jerk, axis=-1).mean() / 100.0)


def vgrf_error_pct_bw(pred: np.ndarray, truth: np.ndarray, mass_kg: float, fps: float) -> float:
    """Mean absolute per-foot vertical GRF error (T, 2) after 7 Hz filtering, % body weight."""
    err = np.abs(lowpass(pred, fps) - lowpass(truth, fps))
    return float(100 * err.mean() / (mass_kg * GRAVITY))


def drift_m(pred_root: np.ndarray, truth_root: np.ndarray, frames: int) -> float:
    """Root position error after `frames` frames (the last frame of a sequence exactly that
    long); NaN when the sequence is shorter."""
    n = pred_root.shape[0]
    if n < frames:  # noqa: SIM300
        return float("nan")
    k = min(frames, n - 1)
    return float(np.linalg.norm(pred_root[k] - truth_root[k]))
