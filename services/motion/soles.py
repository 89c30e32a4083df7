"""Where a Motion's feet touch the floor: sole points in the world, and stance-phase sliding.

The contact point of a foot at a frame is its lowest sole point (skeleton.sole_points: heel,
ball, toe tip; of points within FLAT_TOL of the lowest, the one nearest the toes), or the
ankle joint when the foot is flat (all three within FLAT_TOL of the lowest). A stance phase's
slide is the horizontal path length travelled by the contact point: the sum over consecutive
frames of how far the point chosen at the earlier frame moves to the later
one. A planted foot rolling over its heel or toes does not slide; a foot
dragged along the floor does.
"""

from __future__ import annotations

import numpy as np

from services.body import rotations as rot
from services.body.skeleton import FOOT_JOINTS, TOE_JOINTS, sole_points
from services.motion.clip import Motion

SOLE_POINTS = ("heel", "ball", "toe")
FLAT_TOL = 1e-4  # m


def sole_positions(motion: Motion) -> np.ndarray:
    """World positions (T, 2, 3, 3) of the [left, right] × [heel, ball, toe] sole points."""
    pos, glob = motion.global_pose()
    return sole_positions_from_pose(motion, pos, glob)


def sole_positions_from_pose(motion: Motion, pos: np.ndarray, glob: np.ndarray) -> np.ndarray:
    """As sole_positions, from already computed global joint positions and rotations."""
    skel = motion.skeleton
    out = np.empty((pos.shape[0], 2, 3, 3))
    for side in (0, 1):
        sp = sole_points(skel, side)
        a, t = FOOT_JOINTS[side], TOE_JOINTS[side]
        for i, name in enumerate(SOLE_POINTS):
            body = t if name == "toe" else a
            local = np.broadcast_to(sp[name], (pos.shape[0], 3))
            out[:, side, i] = pos[:, body] + rot.quat_apply(glob[:, body], local)
    return out


def contact_runs(contact: np.ndarray) -> list[tuple[int, int]]:
    """(first, last) frame of each run of True in a boolean vector."""
    c = np.concatenate([[False], np.asarray(contact, dtype=bool), [False]])
    d = np.diff(c.astype(np.int8))
    return list(zip(np.flatnonzero(d == 1), np.flatnonzero(d == -1) - 1, strict=True))


def stance_slides(motion: Motion) -> list[tuple[int, int, int, float]]:
    """(side, first frame, last frame, slide in m) for every stance phase in motion.contact."""
    if motion.contact is None:
        raise ValueError("the motion has no contact labels")
    pos, glob = motion.global_pose()
    soles = sole_positions_from_pose(motion, pos, glob)
    out = []
    for side in (0, 1):
        pts = np.concatenate([soles[:, side], pos[:, FOOT_JOINTS[side]][:, None]], axis=1)
        z = soles[:, side, :, 2]
        low = z - z.min(axis=1, keepdims=True) < FLAT_TOL
        last = 2 - np.argmax(low[:, ::-1], axis=1)  # toe-most of the points at the bottom
        choice = np.where(low.all(axis=1), 3, last)
        for a, b in contact_runs(motion.contact[:, side] > 0.5):
            if b <= a:
                out.append((side, int(a), int(b), 0.0))
                continue
            f = np.arange(a, b)
            step = pts[f + 1, choice[f], :2] - pts[f, choice[f], :2]
            out.append((side, int(a), int(b), float(np.linalg.norm(step, axis=-1).sum())))
    return out
