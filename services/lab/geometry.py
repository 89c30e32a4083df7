"""Segment geometry: right-handed frames from two marker directions (`_frame`), the rotation
of an SMPL body from its rest pose (`_segment_quat`: the measured frame times the same
construction on the rest pose), and the rest-pose frames (REST) of thigh, shank, foot, upper arm
and forearm from the skeleton's rest offsets, with the SMPL joints that move those bodies (HIP,
KNEE, ANKLE, TOE, SHOULDER, ELBOW, WRIST).
"""

from __future__ import annotations

import numpy as np

from services.body import rotations as rot
from services.body.skeleton import REST_OFFSETS


def unit(v: np.ndarray) -> np.ndarray:
    return v / np.maximum(np.linalg.norm(v, axis=-1, keepdims=True), 1e-12)


def _frame(primary: np.ndarray, hint: np.ndarray, p: int, h: int) -> np.ndarray:
    """Rotation matrices (…, 3, 3) whose column p is along `primary` and column h in the plane
    of primary and `hint` (right-handed)."""
    a = unit(primary)
    b = unit(hint - (hint * a).sum(-1, keepdims=True) * a)
    k = 3 - p - h
    c = np.cross(a, b) if (h - p) % 3 == 1 else np.cross(b, a)
    cols = [None, None, None]
    cols[p], cols[h], cols[k] = a, b, c
    return np.stack(cols, axis=-1)


def _segment_quat(measured: np.ndarray, rest: np.ndarray) -> np.ndarray:
    """Global SMPL body rotations (T, 4) from the measured frames (T, 3, 3) and the same
    construction on the rest pose (3, 3)."""
    return rot.matrix_to_quat(measured @ rest.T)


def _rest(p: int, primary: np.ndarray, h: int, hint: np.ndarray) -> np.ndarray:
    return _frame(np.asarray(primary, float), np.asarray(hint, float), p, h)


EY, EZ, EX = np.array([0.0, 1.0, 0.0]), np.array([0.0, 0.0, 1.0]), np.array([1.0, 0.0, 0.0])


def _horizontal(v: np.ndarray) -> np.ndarray:
    return np.array([v[0], v[1], 0.0])


# SMPL joints: 1/2 hips (thigh bodies), 4/5 knees (shanks), 7/8 ankles (feet), 10/11 toes,
# 16/17 shoulders (upper arms), 18/19 elbows (forearms), 20/21 wrists.
HIP, KNEE, ANKLE, TOE = (1, 2), (4, 5), (7, 8), (10, 11)
SHOULDER, ELBOW, WRIST = (16, 17), (18, 19), (20, 21)
REST = {
    "thigh": [_rest(2, -REST_OFFSETS[KNEE[s]], 1, EY) for s in range(2)],
    "shank": [_rest(2, -REST_OFFSETS[ANKLE[s]], 1, EY) for s in range(2)],
    # the foot's secondary axis is the shank's medio-lateral one (Plug-in Gait style)
    "foot": [_rest(0, _horizontal(REST_OFFSETS[TOE[s]]), 1,
                   _rest(2, -REST_OFFSETS[ANKLE[s]], 1, EY)[:, 1]) for s in range(2)],
    "upper_arm": [_rest(1, REST_OFFSETS[ELBOW[s]], 0, EX) for s in range(2)],
    "forearm": [_rest(1, REST_OFFSETS[WRIST[s]], 0, EX) for s in range(2)],
}
