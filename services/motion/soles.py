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
from services.body.skeleton import FOOT_JOINTS, TOE_JOINTS, Skeleton, sole_points
from services.motion.clip import Motion
from services.signals import contact_runs

SOLE_POINTS = ("heel", "ball", "toe")
FLAT_TOL = 1e-4  # m


def sole_world(skel: Skeleton, joint_pos: np.ndarray, global_quat: np.ndarray) -> np.ndarray:
    """World positions (…, 2, 3, 3) of the [left, right] × [heel, ball, toe] sole points from
    global joint positions (…, 24, 3) and rotations (…, 24, 4)."""
    out = np.empty((*joint_pos.shape[:-2], 2, 3, 3))
    for side in (0, 1):
        sp = sole_points(skel, side)
        a, t = FOOT_JOINTS[side], TOE_JOINTS[side]
        for i, name in enumerate(SOLE_POINTS):
            body = t if name == "toe" else a
            local = np.broadcast_to(sp[name], (*joint_pos.shape[:-2], 3))
            out[..., side, i, :] = joint_pos[..., body, :] + rot.quat_apply(
                global_quat[..., body, :], local)
    return out


def sole_positions(motion: Motion) -> np.ndarray:
    """World positions (T, 2, 3, 3) of a Motion's sole points (sole_world)."""
    pos, glob = motion.global_pose()
    return sole_world(motion.skeleton, pos, glob)


def contact_point_steps(soles: np.ndarray, foot_pos: np.ndarray) -> np.ndarray:
    """(T − 1, 2) horizontal distance (m) each foot's contact point (module docstring) moves
    from one frame to the next, the point chosen at the earlier frame; soles (T, 2, 3, 3) from
    sole_world, foot_pos (T, 2, 3) the ankle joints."""
    out = np.empty((soles.shape[0] - 1, 2))
    for side in (0, 1):
        pts = np.concatenate([soles[:, side], foot_pos[:, side, None]], axis=1)  # (T, 4, 3)
        z = soles[:, side, :, 2]
        low = z - z.min(axis=1, keepdims=True) < FLAT_TOL
        last = 2 - np.argmax(low[:, ::-1], axis=1)  # toe-most of the points at the bottom
        choice = np.where(low.all(axis=1), 3, last)[:-1]
        f = np.arange(soles.shape[0] - 1)
        step = pts[f + 1, choice, :2] - pts[f, choice, :2]
        out[:, side] = np.linalg.norm(step, axis=-1)
    return out


def stance_slides(motion: Motion) -> list[tuple[int, int, int, float]]:
    """(side, first frame, last frame, slide in m) for every stance phase in motion.contact."""
    if motion.contact is None:
        raise ValueError("the motion has no contact labels")
    pos, glob = motion.global_pose()
    steps = contact_point_steps(sole_world(motion.skeleton, pos, glob), pos[:, list(FOOT_JOINTS)])
    out = []
    for side in (0, 1):
        for a, b in contact_runs(motion.contact[:, side] > 0.5):
            out.append((side, int(a), int(b), float(steps[a:b, side].sum())))
    return out
