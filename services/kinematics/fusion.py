"""Walking speed from the stationary foot: foot-IMU odometry fused into KinematicsNet's global
velocities.

The network's root velocity carries the within-stride shape well, but its stride mean (the
walking speed) has a domain gap on real signals; the zero-velocity-updated foot paths
(services.sensors.odometry) measure each stride to a few per cent. The fusion replaces the
low-frequency horizontal part of the root velocity with what the planted feet say:

* while foot s stands still its odometric position p_s is where the foot is, and the network's
  root-relative ankle (joint_rel, its well-estimated part) places the root at
  Q_s = p_s − rel_s (horizontal). Still runs longer than SEGMENT_S (standing) are cut into
  pieces of at most that length;
* windows: from one still run (or piece) of a foot to its next, when the stride between them is
  reliable. Over a window the root must progress as Q_s does, compared as means over the two
  runs: mean_J'(Q_s − R) − mean_J(Q_s − R), R the network's integrated root. A recording that
  starts or ends mid-stride adds the foot's partial strides (odometry integrated backwards
  from its first still run to frame 0, forwards from its last to the end): windows from frame
  0 to the first still run and from the last still run to the last frame;
* regions: the union of overlapping windows. A region is corrected only when each foot makes
  at least MIN_STRIDES reliable strides in it, a partial one that moves the foot at least
  MIN_PARTIAL_M counting (standing, a single step, no stance: no correction);
* in a region the correction c(t) (2-D, m/s) is piecewise linear on nodes NODE_S apart, zero at
  the region's ends inside the recording, and solves the least-squares problem
  Σ_windows (window integral of c − target)² + SMOOTHNESS · Σ_nodes |second difference of c|²:
  over every stride the corrected root progresses as the planted feet say, and c is the
  smoothest correction that achieves it;
* c is added to the horizontal velocity of all six key joints (root, head, wrists, feet), so
  relative velocities, the within-stride shape and the vertical stay the network's. Outside
  the regions the network's velocity stands alone; the estimate's notes say on how much of
  the recording (frames, and share of the distance travelled).

Whole-sequence (a window looks one stride ahead); services.kinematics.infer.estimate applies it
to every estimate the pipeline, the evaluation and DynamicsNet training use.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np
from scipy import sparse
from scipy.sparse.linalg import spsolve

from services.body.skeleton import FOOT_JOINTS, KEY_JOINTS
from services.kinematics.features import KinematicEstimate
from services.sensors.odometry import FootOdometry, positions, session_odometry
from services.signals import contact_runs

SEGMENT_S = 0.5
MIN_STRIDES = 1
MIN_PARTIAL_M = 0.1
NODE_S = 0.5
SMOOTHNESS = 0.2
RIDGE = 1e-9


@dataclass(frozen=True)
class Correction:
    """The horizontal velocity correction (T, 2) m/s, the windows (W, 4) [first, last frame of
    the first still run, first, last frame of the second] it was fitted on, and the corrected
    regions (G, 2) [first, last frame]."""

    velocity: np.ndarray
    windows: np.ndarray
    regions: np.ndarray

    def covered(self, T: int) -> np.ndarray:
        """Frames (T,) inside a corrected region."""
        out = np.zeros(T, bool)
        for r0, r1 in self.regions:
            out[r0:r1 + 1] = True
        return out


def still_pieces(foot: FootOdometry, fps: float) -> list[tuple[int, int]]:
    """The foot's still runs (first, last frame), those longer than SEGMENT_S cut into equal
    pieces of at most that length."""
    out: list[tuple[int, int]] = []
    most = max(1, int(round(SEGMENT_S * fps)))
    for first, last in contact_runs(foot.still):
        n = -(-(last - first + 1) // most)
        edges = np.linspace(first, last + 1, n + 1).round().astype(int)
        out += [(int(a), int(b) - 1) for a, b in zip(edges[:-1], edges[1:], strict=True)]
    return out


def foot_windows(foot: FootOdometry, fps: float) -> list[tuple[int, int, int, int]]:
    """Consecutive still pieces (J, J') of one foot tied by a reliable stride (or by the same
    still run): (first J, last J, first J', last J')."""
    pieces = still_pieces(foot, fps)
    out = []
    for (a0, a1), (b0, b1) in zip(pieces[:-1], pieces[1:], strict=True):
        if foot.reliable[a0:b1 + 1].all():
            out.append((a0, a1, b0, b1))
    if pieces:
        T = foot.still.shape[0]
        for st in foot.partial:
            if not st.reliable:
                continue
            if st.start == 0:  # frame 0 → the first still piece
                out.insert(0, (0, 0, *pieces[0]))
            elif st.end == T - 1:  # the last still piece → the last frame
                out.append((*pieces[-1], T - 1, T - 1))
    return out


def region_strides(foot: FootOdometry, r0: int, r1: int) -> int:
    """Reliable strides of the foot within frames r0..r1, partial ones that move it at least
    MIN_PARTIAL_M included."""
    full = sum(1 for st in foot.reliable_strides if r0 <= st.start and st.end <= r1)
    part = sum(1 for st in foot.partial if st.reliable and st.length_m >= MIN_PARTIAL_M
               and r0 <= st.start and st.end <= r1)
    return full + part


def _hat_matrix(frames: np.ndarray, nodes: np.ndarray) -> sparse.csr_matrix:
    """Linear-interpolation weights (F, N) of the node values at the frames."""
    j = np.clip(np.searchsorted(nodes, frames, side="right") - 1, 0, len(nodes) - 2)
    w = (frames - nodes[j]) / (nodes[j + 1] - nodes[j])
    rows = np.concatenate([np.arange(len(frames))] * 2)
    cols = np.concatenate([j, j + 1])
    return sparse.csr_matrix((np.concatenate([1 - w, w]), (rows, cols)),
                             shape=(len(frames), len(nodes)))


def _window_weights(a0: int, a1: int, b0: int, b1: int) -> tuple[np.ndarray, np.ndarray]:
    """Frames i and weights ω_i with mean_J' C − mean_J C = Σ ω_i c_i / fps, where
    C(t) = Σ_{i<t} c_i / fps (the convention of integrated_root)."""
    i = np.arange(a0, b1)
    w = np.ones(len(i))
    nj, nk = a1 - a0 + 1, b1 - b0 + 1
    in_j = i <= a1
    w[in_j] = 1.0 - (a1 - i[in_j]) / nj
    in_k = i >= b0
    w[in_k] = (b1 - i[in_k]) / nk
    return i, w


def _solve_region(r0: int, r1: int, windows: list[tuple[int, int, int, int]],
                  target: np.ndarray, T: int, fps: float) -> np.ndarray:
    """The correction (r1 − r0 + 1, 2) over one region fitting the window targets (W, 2)."""
    n = max(3, int(np.ceil((r1 - r0) / (NODE_S * fps))) + 1)  # one free node at least
    nodes = np.linspace(r0, r1, n)
    B = _hat_matrix(np.arange(r0, r1 + 1, dtype=float), nodes)
    parts = [_window_weights(*w) for w in windows]
    rows = np.concatenate([np.full(len(i), k) for k, (i, _) in enumerate(parts)])
    cols = np.concatenate([i - r0 for i, _ in parts])
    vals = np.concatenate([w for _, w in parts]) / fps
    S = sparse.csr_matrix((vals, (rows, cols)), shape=(len(windows), r1 - r0 + 1))
    free = np.ones(n, bool)
    free[0] = r0 == 0  # zero at a region's end inside the recording
    free[-1] = r1 == T - 1
    A = (S @ B).tocsc()[:, free]
    k = int(free.sum())
    if k > 2:
        D = sparse.diags([1.0, -2.0, 1.0], [0, 1, 2], shape=(k - 2, k))
        M = A.T @ A + SMOOTHNESS * (D.T @ D)
    else:
        M = A.T @ A
    M = (M + RIDGE * sparse.eye(k)).tocsc()
    x = np.zeros((n, 2))
    x[free] = np.column_stack([spsolve(M, A.T @ target[:, d]) for d in range(2)])
    return np.asarray(B @ x)


def velocity_correction(root_vel: np.ndarray, ankle_rel: np.ndarray,
                        feet: tuple[FootOdometry, FootOdometry], fps: float
                        ) -> Correction | None:
    """The correction of a root velocity (T, 3), given the root-relative ankles (T, 2, 3) of
    the same estimate and both feet's odometry; None where no region qualifies."""
    v = np.asarray(root_vel, dtype=np.float64)
    rel = np.asarray(ankle_rel, dtype=np.float64)
    if v.ndim != 2 or v.shape[1] != 3:
        raise ValueError(f"root_vel has shape {v.shape}; expected (T, 3)")
    T = v.shape[0]
    if rel.shape != (T, 2, 3):
        raise ValueError(f"ankle_rel has shape {rel.shape}; expected ({T}, 2, 3)")
    for name, x in (("root_vel", v), ("ankle_rel", rel)):
        if not np.isfinite(x).all():
            raise ValueError(f"{name} has non-finite values (NaN or inf)")
    for side, foot in zip(("left", "right"), feet, strict=True):
        if foot.position.shape != (T, 3):
            raise ValueError(f"{side} foot odometry has {foot.position.shape[0]} frames, "
                             f"the root velocity {T}")
    R = positions(v[:, :2], fps)
    windows, targets = [], []
    for s, foot in enumerate(feet):
        y = foot.position[:, :2] - rel[:, s, :2] - R  # where the planted foot puts the root
        for a0, a1, b0, b1 in foot_windows(foot, fps):
            windows.append((a0, a1, b0, b1))
            targets.append(y[b0:b1 + 1].mean(axis=0) - y[a0:a1 + 1].mean(axis=0))
    out = np.zeros((T, 2))
    used: list[tuple[int, int, int, int]] = []
    regions: list[tuple[int, int]] = []
    span = np.zeros(T, bool)
    for a0, _, _, b1 in windows:
        span[a0:b1 + 1] = True
    for r0, r1 in contact_runs(span):
        idx = [k for k, w in enumerate(windows) if r0 <= w[0] and w[3] <= r1]
        strides = [region_strides(f, r0, r1) for f in feet]
        if min(strides) < MIN_STRIDES:
            continue
        wins = [windows[k] for k in idx]
        out[r0:r1 + 1] = _solve_region(r0, r1, wins, np.asarray([targets[k] for k in idx]),
                                       T, fps)
        used += wins
        regions.append((r0, r1))
    if not regions:
        return None
    return Correction(velocity=out, windows=np.asarray(used, dtype=int).reshape(-1, 4),
                      regions=np.asarray(regions, dtype=int).reshape(-1, 2))


def fuse_odometry(est: KinematicEstimate, session, use_insoles: bool = True
                  ) -> KinematicEstimate:
    """The estimate with its key-joint velocities corrected by the session's foot odometry
    (stillness from the insoles' contact too unless `use_insoles` is false); the estimate
    itself when a foot IMU is synthetic or no region qualifies."""
    kv, share, notes = fused_velocities(est.key_vel, est.joint_rel[:, list(FOOT_JOINTS)],
                                        float(est.fps), session, use_insoles, est.notes)
    return replace(est, key_vel=kv, network_filled=share, notes=notes)


def fused_velocities(key_vel: np.ndarray, ankle_rel: np.ndarray, fps: float, session,
                     use_insoles: bool = True, notes: tuple[str, ...] = ()
                     ) -> tuple[np.ndarray, float, tuple[str, ...]]:
    """`fuse_odometry` on an estimate's key-joint velocities (T, 6, 3) and root-relative
    ankles (T, 2, 3): (the velocities, the network's share of the path, the notes)."""
    kv = np.asarray(key_vel)
    if kv.ndim != 3 or kv.shape[2] != 3:
        raise ValueError(f"key_vel has shape {kv.shape}; expected (T, 6, 3)")
    T = kv.shape[0]
    if session.num_frames != T:
        raise ValueError(f"the session has {session.num_frames} frames, the estimate {T}")
    if abs(fps - float(session.fps)) > 1e-6 * float(session.fps):
        raise ValueError(f"estimate at {fps} Hz, session at {session.fps} Hz")
    left, right = session_odometry(session, use_insoles)
    if left is None or right is None:
        return kv, 1.0, (*notes, "walking speed from KinematicsNet alone: a foot IMU is "
                                 "synthetic")
    corr = velocity_correction(kv[:, KEY_JOINTS.index(0)], ankle_rel, (left, right), fps)
    if corr is None:
        return kv, 1.0, (*notes, "walking speed from KinematicsNet alone: no stretch with a "
                                 "stride of each foot for the foot odometry to bound")
    kv = kv.copy()
    kv[:, :, :2] += corr.velocity[:, None, :]
    covered = corr.covered(T)
    share = network_share(kv[:, 0, :2], covered)
    if share > 0.0:
        notes = (*notes, f"KinematicsNet's velocity alone filled {100 * share:.1f} % of the "
                         f"path ({int((~covered).sum())} of {T} frames no foot stance bounds)")
    return kv, share, notes


def network_share(root_vel_xy: np.ndarray, covered: np.ndarray) -> float:
    """Share of the distance travelled (horizontal speed summed over frames) on frames outside
    the corrected regions; the share of frames when nothing moves."""
    speed = np.linalg.norm(np.asarray(root_vel_xy, dtype=np.float64), axis=-1)
    total = float(speed.sum())
    if total <= 1e-9:
        return float((~covered).mean())
    return float(speed[~covered].sum()) / total
