"""A centre-of-mass path the humanoid can balance on, near the estimate's.

The estimate's motion is kinematic: its centre of mass often asks for a zero-moment point
(ZMP, where the ground reaction must act) outside the feet that stand, which no contact
force can give, so a controller tracking it tips over in a few steps. On the linear inverted
pendulum (Kajita 2003) the ZMP of a path x is p = x − ẍ / ω², ω² = (g + z̈) / z. The
feasible path solves, per horizontal axis, the banded least squares

    min  Σ w_zmp · (p_t(x) − p*_t)²  +  Σ (x_t − x̂_t)²

where x̂ is the estimate's centre of mass and p* its ZMP moved into the support polygon of
the planned stance feet (inset by SUPPORT_MARGIN_M); frames with no stance foot carry no ZMP
term. Two passes: p* is recomputed from the first solution.
"""

from __future__ import annotations

import numpy as np
from scipy.sparse import diags, identity
from scipy.sparse.linalg import spsolve

from services.body import rotations as rot
from services.body.skeleton import FOOT_HALF_WIDTH, HEEL_BACK, TOE_AHEAD, TOE_JOINTS, Skeleton

SUPPORT_MARGIN_M = 0.02
W_ZMP = 100.0


def _sole_local(skel: Skeleton, side: int, margin: float) -> np.ndarray:
    """Corners (4, 2) of a flat sole in its ankle's heading frame, counter-clockwise: the
    heel's two (x back of the ankle, y about the ankle) and the toe tip's two (y about the
    toe joint), shrunk by `margin` on every side."""
    s = skel.scale
    toe = skel.offsets[TOE_JOINTS[side]]
    w = FOOT_HALF_WIDTH * s - margin
    xh, xt = -HEEL_BACK * s + margin, toe[0] + TOE_AHEAD * s - margin
    return np.array([[xh, -w], [xt, toe[1] - w], [xt, toe[1] + w], [xh, w]])


def _headings(foot_quat: np.ndarray) -> np.ndarray:
    """Unit horizontal forward directions (…, 2) of the feet."""
    fwd = rot.quat_apply(foot_quat, np.array([1.0, 0.0, 0.0]))[..., :2]
    return fwd / np.maximum(np.linalg.norm(fwd, axis=-1, keepdims=True), 1e-9)


def sole_corners(skel: Skeleton, ankle: np.ndarray, quat: np.ndarray, side: int,
                 margin: float = 0.0) -> np.ndarray:
    """Horizontal corners (4, 2) of a flat sole under an ankle at `ankle` (3,) with heading
    from `quat`, shrunk by `margin` (m) on every side."""
    return _corners(ankle[:2], _headings(quat[None])[0], _sole_local(skel, side, margin))


def _corners(ankle: np.ndarray, fwd: np.ndarray, local: np.ndarray) -> np.ndarray:
    lat = np.array([-fwd[1], fwd[0]])
    return ankle + local[:, :1] * fwd + local[:, 1:] * lat


# ordered pairs (i, j), i != j, of the corners of one sole (4) or of two (8), and per pair
# which vertices are its own ends
_PAIRS = {k: np.array([(i, j) for i in range(k) for j in range(k) if i != j])
          for k in (4, 8)}
_ENDS = {k: (np.arange(k) == p[:, :1]) | (np.arange(k) == p[:, 1:]) for k, p in _PAIRS.items()}


def _project(points: np.ndarray, polys: np.ndarray) -> np.ndarray:
    """The nearest points (n, 2) of the convex hulls of polygons (n, k, 2) (vertices in any
    order) to `points` (n, 2), all frames at once. The hull's counter-clockwise edges are the
    vertex pairs (i, j) with every other vertex on the left of i → j or on the segment itself
    (a vertex on the line beyond it makes the longer pair the edge; a repeated vertex counts
    once). A point on the left of every edge is inside and stays; any other goes to the
    nearest point of the nearest edge, a tie going to the edge met first counter-clockwise
    from the hull's lowest-leftmost vertex (where a monotone-chain hull starts)."""
    k = polys.shape[1]
    i, j = _PAIRS[k].T
    ends = _ENDS[k]
    a = polys[:, i]  # (n, P, 2): each pair's start and direction
    e = polys[:, j] - a
    rel_v = polys[:, None, :, :] - a[:, :, None, :]  # (n, P, k, 2)
    cross_v = e[..., None, 0] * rel_v[..., 1] - e[..., None, 1] * rel_v[..., 0]
    ee = (e * e).sum(axis=2)
    fine = (cross_v > 0.0) | ends
    on_line = (cross_v == 0.0) & ~ends
    if on_line.any():  # collinear or repeated vertices (rare): on the segment, or a copy
        along = (rel_v * e[..., None, :]).sum(axis=3)
        fine |= on_line & (along >= 0.0) & (along <= ee[..., None])
        repeat = ((polys[:, :, None, :] == polys[:, None, :, :]).all(axis=3)
                  & np.tri(k, k, -1, dtype=bool)).any(axis=2)
        edge = fine.all(axis=2) & ~repeat[:, i] & ~repeat[:, j]
    else:
        edge = fine.all(axis=2)
    rel = points[:, None, :] - a
    left = e[..., 0] * rel[..., 1] - e[..., 1] * rel[..., 0] >= 0.0
    inside = (left | ~edge).all(axis=1)
    u = np.clip((rel * e).sum(axis=2) / np.maximum(ee, 1e-12), 0.0, 1.0)
    q = a + u[..., None] * e
    dist = ((q - points[:, None, :]) ** 2).sum(axis=2)
    dist[~edge] = np.inf
    # counter-clockwise from the lowest-leftmost vertex the edges turn from (−90°, 90°) on
    angle = np.arctan2(e[..., 1], e[..., 0])
    order = np.where(angle <= -0.5 * np.pi, angle + 2.0 * np.pi, angle)
    order[dist > dist.min(axis=1, keepdims=True)] = np.inf
    out = q[np.arange(points.shape[0]), np.argmin(order, axis=1)]
    out[inside] = points[inside]
    return out


def _into_support(p: np.ndarray, ankles: np.ndarray, fwd: np.ndarray, standing: np.ndarray,
                  soles: list[np.ndarray]) -> np.ndarray:
    """The points p (T, 2) moved into each frame's support polygon (the convex hull of the
    standing soles); a point inside a sole, or a frame with no foot down, stays."""
    out = p.copy()
    inside = np.zeros(p.shape[0], dtype=bool)
    for side in (0, 1):
        d = p - ankles[:, side]
        local = np.column_stack([(d * fwd[:, side]).sum(axis=1),
                                 d[:, 1] * fwd[:, side, 0] - d[:, 0] * fwd[:, side, 1]])
        poly = soles[side]
        edge = np.roll(poly, -1, axis=0) - poly  # counter-clockwise: inside is on the left
        rel = local[:, None, :] - poly[None]
        left = edge[None, :, 0] * rel[..., 1] - edge[None, :, 1] * rel[..., 0] >= 0.0
        inside |= standing[:, side] & left.all(axis=1)
    todo = standing.any(axis=1) & ~inside
    # the sole corners (T, 2, 4, 2) of every frame, as `_corners` places them
    lat = np.stack([-fwd[..., 1], fwd[..., 0]], axis=-1)
    local = np.stack(soles)  # (2, 4, 2)
    corners = (ankles[:, :, None, :] + local[None, :, :, :1] * fwd[:, :, None, :]
               + local[None, :, :, 1:] * lat[:, :, None, :])
    for feet in ([0], [1], [0, 1]):  # the frames of each set of standing feet
        rows = np.flatnonzero(todo & (standing == np.isin([0, 1], feet)).all(axis=1))
        if rows.size:
            polys = corners[rows][:, feet].reshape(rows.size, 4 * len(feet), 2)
            out[rows] = _project(p[rows], polys)
    return out


def _zmp(x: np.ndarray, inv_w2: np.ndarray, dt: float) -> np.ndarray:
    acc = np.zeros_like(x)
    acc[1:-1] = (x[2:] - 2.0 * x[1:-1] + x[:-2]) / (dt * dt)
    return x - inv_w2[:, None] * acc


def feasible_com(com: np.ndarray, stance: np.ndarray, foot_pos: np.ndarray,
                 foot_quat: np.ndarray, height_m: float, fps: float,
                 passes: int = 2) -> np.ndarray:
    """The balanced centre-of-mass path (T, 3): the horizontal components of `com` (T, 3)
    adjusted as in the module docstring; the height is kept."""
    T = com.shape[0]
    if T < 5:
        return com.copy()
    dt = 1.0 / fps
    skel = Skeleton(height_m)
    z = com[:, 2]
    zdd = np.zeros(T)
    zdd[1:-1] = (z[2:] - 2.0 * z[1:-1] + z[:-2]) / (dt * dt)
    inv_w2 = z / np.maximum(9.81 + zdd, 1.0)
    fwd = _headings(foot_quat)
    soles = [_sole_local(skel, side, SUPPORT_MARGIN_M) for side in (0, 1)]
    standing = stance.astype(bool)
    weight = np.where(standing.any(axis=1), W_ZMP, 0.0)
    # ZMP operator Z x = x − inv_w2 · D2 x, with D2 zero on the end frames
    c = inv_w2 / (dt * dt)
    main = 1.0 + 2.0 * c
    main[[0, -1]] = 1.0
    lower = -c[1:].copy()
    upper = -c[:-1].copy()
    lower[-1] = 0.0
    upper[0] = 0.0
    Z = diags([lower, main, upper], [-1, 0, 1], format="csr")
    W = diags(weight)
    A = (Z.T @ W @ Z + identity(T)).tocsc()
    x = com[:, :2].copy()
    for _ in range(passes):
        p = _zmp(x, inv_w2, dt)
        target = _into_support(p, foot_pos[..., :2], fwd, standing, soles)
        rhs = Z.T @ (weight[:, None] * target) + com[:, :2]
        x = np.column_stack([spsolve(A, rhs[:, k]) for k in range(2)])
    out = com.copy()
    out[:, :2] = x
    return out
