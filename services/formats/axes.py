"""Units and axes of the lab file formats: marker units (UNIT_M), and the turn from a file whose
vertical axis is x, y or z (optionally signed) into our world (x forward, y left, z up)."""

from __future__ import annotations

import numpy as np

UNIT_M = {"mm": 0.001, "cm": 0.01, "m": 1.0, "meters": 1.0, "millimeters": 0.001}

# ours (x forward, y left, z up) from a file whose vertical axis is `up`: v_ours = M · v_file.
UP_ROTATIONS = {
    "z": np.eye(3),
    "y": np.array([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]]),
    "x": np.array([[0.0, 1.0, 0.0], [0.0, 0.0, 1.0], [1.0, 0.0, 0.0]]),
}


class FormatError(ValueError):
    """A file that cannot be read or written in its format; the message says what is wrong."""


def up_rotation(up: str) -> np.ndarray:
    """Rotation (3, 3) taking a file's coordinates with vertical axis `up` ('x', 'y', 'z', or
    '-x', …) to ours (z up), by an axis permutation (and a half turn for '-')."""
    u = up.strip().lower()
    neg = u.startswith("-")
    u = u.lstrip("+-")
    if u not in UP_ROTATIONS:
        raise FormatError(f"up axis {up!r} must be x, y or z (optionally signed)")
    m = UP_ROTATIONS[u]
    return np.diag([1.0, -1.0, -1.0]) @ m if neg else m


def to_world(x: np.ndarray, m: np.ndarray) -> np.ndarray:
    """Points or vectors (…, 3) in a file's axes turned by m (3, 3) into ours, float64."""
    return np.asarray(x, dtype=np.float64) @ m.T
