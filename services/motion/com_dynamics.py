"""A dynamically consistent horizontal centre-of-mass path for procedural motion.

Keyed pelvis paths look plausible but their horizontal accelerations need a centre of pressure
(ZMP) far outside the feet, which no physical humanoid can reproduce. Here the CoM follows the
linear inverted pendulum ẍ = ω² (x − p), ω² = (g + z̈) / z, over a feasible centre of pressure
p: in single support the path's own ZMP moved into the stance foot, in double support the ZMP
as it is (the support polygon between the feet is wide), in flight ẍ = 0. Discretised at the
frame rate with the path's end points fixed, this is one tridiagonal system; the synthesis
shifts the pelvis by the CoM correction and repeats (each pass moves the path closer to one
whose ZMP stays within the support).
"""

from __future__ import annotations

import numpy as np
from scipy.linalg import solve_banded

from services.motion.foot_motion import FootGeometry, FootTrack
from services.signals import GRAVITY

FOOT_RADIUS_M = 0.035  # half-width of the support around a foot's heel → ball line


def zmp(com: np.ndarray, fps: float) -> np.ndarray:
    """The inverted pendulum's zero-moment point (N, 2) of a CoM path (N, 3), ground at z = 0."""
    dt = 1.0 / fps
    acc = np.gradient(np.gradient(com, dt, axis=0), dt, axis=0)
    scale = np.maximum(com[:, 2], 0.2) / np.maximum(GRAVITY + acc[:, 2], 1.0)
    return com[:, :2] - scale[:, None] * acc[:, :2]


def _project_on_foot(p: np.ndarray, heel: np.ndarray, ball: np.ndarray, radius: float
                     ) -> np.ndarray:
    """Points p (N, 2) moved into the stadium of `radius` around the segments heel → ball."""
    d = ball - heel
    s = np.clip(((p - heel) * d).sum(-1) / np.maximum((d * d).sum(-1), 1e-9), 0.0, 1.0)
    c = heel + s[:, None] * d
    r = p - c
    n = np.linalg.norm(r, axis=-1, keepdims=True)
    return c + r * np.minimum(1.0, radius / np.maximum(n, 1e-9))


def feasible_cop(com: np.ndarray, tracks: tuple[FootTrack, FootTrack],
                 geos: tuple[FootGeometry, FootGeometry], fps: float
                 ) -> tuple[np.ndarray, np.ndarray]:
    """The centre of pressure (N, 2) the CoM path should have, and the support flag (N,).

    In single support the path's own ZMP moved into the stance foot (a stadium around its
    heel → ball line); in double support the ZMP as it is (the support polygon is wide);
    no support (flight): no constraint."""
    p = zmp(com, fps)
    on = np.stack([tr.contact.astype(bool) for tr in tracks], axis=-1)
    out = p.copy()
    for side, (track, geo) in enumerate(zip(tracks, geos, strict=True)):
        single = on[:, side] & ~on[:, 1 - side]
        if not single.any():
            continue
        c, sn = np.cos(track.yaw[single]), np.sin(track.yaw[single])

        def world(local: np.ndarray, c: np.ndarray = c, sn: np.ndarray = sn,
                  ankle: np.ndarray = track.pos[single, :2]) -> np.ndarray:
            return ankle + np.stack([c * local[0] - sn * local[1],
                                     sn * local[0] + c * local[1]], axis=-1)

        out[single] = _project_on_foot(p[single], world(geo.heel[:2]), world(geo.ball[:2]),
                                       FOOT_RADIUS_M)
    return out, on.any(axis=1)


def lipm_com(cop: np.ndarray, support: np.ndarray, com: np.ndarray, fps: float) -> np.ndarray:
    """The horizontal CoM path (N, 2) obeying the inverted pendulum over `cop` where `support`
    (free flight elsewhere), with the first and last frames of `com` (N, 3) kept (its height
    sets the pendulum's length)."""
    n = com.shape[0]
    if n < 3:
        return com[:, :2].copy()
    dt = 1.0 / fps
    z = np.maximum(com[:, 2], 0.2)
    zdd = np.gradient(np.gradient(com[:, 2], dt), dt)
    omega2 = np.clip(GRAVITY + zdd, 0.0, None) / z
    c = np.where(support, omega2 * dt * dt, 0.0)
    ab = np.zeros((3, n))
    ab[0, 1:] = -1.0
    ab[1] = 2.0 + c
    ab[2, :-1] = -1.0
    rhs = c[:, None] * cop
    # Dirichlet ends: rows 0 and n−1 become x = com
    ab[1, 0] = ab[1, -1] = 1.0
    ab[0, 1] = 0.0
    ab[2, -2] = 0.0
    rhs[0], rhs[-1] = com[0, :2], com[-1, :2]
    return solve_banded((1, 1), ab, rhs)
