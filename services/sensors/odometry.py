"""Foot-IMU odometry: each foot's path from its free acceleration with zero-velocity updates.

A foot is *still* (its velocity is zero) on frames where its insole reports contact and its IMU
barely moves: within each contact, angular rate (from `imu_ori`) and free acceleration at most
FLOOR_GAIN times their FLOOR_QUANTILE over that contact (the sensor's noise floor there),
clipped to OMEGA_RANGE and ACC_RANGE. Gaps shorter than MIN_SWING_S inside one contact are
filled and still runs shorter than MIN_STILL_FRAMES dropped. Between two still runs (a *swing*)
the acceleration is integrated to velocity from zero and the velocity error found at the next
still frame is removed linearly in time (`zupt_velocity`); positions are the integral of that
velocity (`positions`).

Each swing of a foot between two still runs is a stride of that foot: its horizontal
displacement is the distance between consecutive foot placements. A stride is reliable when it
is plausible as one: at most MAX_SWING_S long, a velocity error before de-drifting of at most
MAX_DRIFT_MPS, at most MAX_STRIDE_M long, and, when the foot leaves the ground, a peak
acceleration of at least MIN_SWING_ACC_MPS2 (a foot IMU that reads nothing while the insole
sees steps is not measuring the foot). Movement before the first or after the last still run is
integrated from it (backward or forward; no drift to remove) and trusted when at most
MAX_EDGE_S long: a *partial stride* from the recording's first frame to the first still frame,
or from the last still frame to the last frame (a recording that starts or ends mid-stride).
Conventions (DESIGN §5): 60 Hz after ingest, `imu_acc` free acceleration (gravity removed) in
the world frame, z up, m/s²; `imu_ori` w, x, y, z.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from services.body import rotations as rot
from services.signals import contact_runs

FLOOR_QUANTILE = 0.1
FLOOR_GAIN = 3.0
OMEGA_RANGE = (0.15, 0.5)  # rad/s
ACC_RANGE = (0.3, 1.0)  # m/s²
MIN_STILL_FRAMES = 2
MIN_SWING_S = 0.1
MAX_SWING_S = 2.0
MAX_EDGE_S = 1.0
MAX_DRIFT_MPS = 1.0
MAX_STRIDE_M = 2.5
MIN_SWING_ACC_MPS2 = 2.0
FOOT_SENSORS = (2, 3)  # left_foot, right_foot in the session's sensor order
FOOT_DEVICES = ("left_foot", "right_foot")


@dataclass(frozen=True)
class Swing:
    """Frames first..last of a movement between two still frames, and the norm of the raw
    integrated velocity at the still frame after it (the drift removed), m/s."""

    first: int
    last: int
    drift_mps: float


@dataclass(frozen=True)
class Stride:
    """One swing of a foot: from its last still frame `start` to the next still frame `end`;
    displacement (2,) horizontal, m."""

    start: int
    end: int
    displacement: np.ndarray
    reliable: bool

    @property
    def length_m(self) -> float:
        return float(np.linalg.norm(self.displacement))


@dataclass(frozen=True)
class FootOdometry:
    """One foot's odometry over T frames: still (T,) zero-velocity frames; velocity and
    position (T, 3) world frame (position from 0 at frame 0); reliable (T,) frames whose
    position is tied to the still frames by reliable strides only; the foot's strides; its
    partial strides (frame 0 → first still frame, last still frame → T − 1; reliable when at
    most MAX_EDGE_S long)."""

    still: np.ndarray
    velocity: np.ndarray
    position: np.ndarray
    reliable: np.ndarray
    strides: tuple[Stride, ...]
    partial: tuple[Stride, ...] = ()

    @property
    def reliable_strides(self) -> list[Stride]:
        return [s for s in self.strides if s.reliable]


def _finite(name: str, x: np.ndarray, shape: tuple[int, ...]) -> np.ndarray:
    a = np.asarray(x, dtype=np.float64)
    if a.shape != shape:
        raise ValueError(f"{name} has shape {a.shape}; expected {shape}")
    if not np.isfinite(a).all():
        bad = int((~np.isfinite(a)).reshape(a.shape[0], -1).any(axis=1).sum())
        raise ValueError(f"{name} has non-finite values (NaN or inf) on {bad} frame(s)")
    return a


def _check_fps(fps: float) -> float:
    if not (np.isfinite(fps) and fps > 0):
        raise ValueError(f"fps={fps} must be positive")
    return float(fps)


def zupt_velocity(acc: np.ndarray, still: np.ndarray, fps: float
                  ) -> tuple[np.ndarray, list[Swing]]:
    """Velocity (T, 3) from free acceleration (T, 3) with zero-velocity updates on `still`
    (T,) frames, and the swings between still frames.

    v[t] = v[t-1] + a[t]/fps from zero at the still frame before a swing; the velocity this
    reaches at the still frame after it is the drift, removed as a linear ramp over the swing.
    Movement before the first still frame is integrated backward from it, movement after the
    last forward from it (neither can be de-drifted, neither is a swing). Without any still
    frame the velocity is the plain integral from zero."""
    fps = _check_fps(fps)
    still = np.asarray(still)
    if still.ndim != 1:
        raise ValueError(f"still has shape {still.shape}; expected (T,)")
    a = _finite("acc", acc, (still.shape[0], 3))
    still = still.astype(bool)
    T, dt = a.shape[0], 1.0 / fps
    if not still.any():
        return np.cumsum(a, axis=0) * dt, []
    vel = np.zeros((T, 3))
    swings: list[Swing] = []
    for first, last in contact_runs(~still):
        if first == 0:
            vel[: last + 1] = -np.cumsum(a[1 : last + 2][::-1], axis=0)[::-1] * dt
            continue
        raw = np.cumsum(a[first : last + 1], axis=0) * dt
        if last == T - 1:
            vel[first:] = raw
            continue
        drift = raw[-1] + a[last + 1] * dt  # the velocity reached at the next still frame
        ramp = np.arange(1, last - first + 2)[:, None] / (last - first + 2)
        vel[first : last + 1] = raw - ramp * drift
        swings.append(Swing(first, last, float(np.linalg.norm(drift))))
    return vel, swings


def positions(vel: np.ndarray, fps: float) -> np.ndarray:
    """Positions (T, …) from velocities (T, …): p[0] = 0, p[t] = Σ_{i<t} v[i] / fps — the one
    integration convention of global paths (KinematicEstimate.integrated_root,
    Reference.est_root_pos, the fusion)."""
    fps = _check_fps(fps)
    v = np.asarray(vel, dtype=np.float64)
    return np.concatenate([np.zeros((1, *v.shape[1:])), np.cumsum(v[:-1] / fps, axis=0)])


def still_frames(acc: np.ndarray, ori: np.ndarray, contact: np.ndarray, fps: float
                 ) -> np.ndarray:
    """Zero-velocity frames (T,) of one foot: in contact, angular rate and free acceleration
    low; short gaps inside one contact filled, short still runs dropped."""
    fps = _check_fps(fps)
    c = np.asarray(contact)
    if c.ndim != 1:
        raise ValueError(f"contact has shape {c.shape}; expected (T,)")
    T = c.shape[0]
    a = _finite("acc", acc, (T, 3))
    q = _finite("ori", ori, (T, 4))
    c = _finite("contact", c, (T,)) > 0.5
    if T < 2:
        raise ValueError(f"odometry needs at least 2 frames, got {T}")
    omega = np.linalg.norm(rot.angular_velocity(rot.quat_normalize(q), fps), axis=-1)
    acc_n = np.linalg.norm(a, axis=-1)
    low = np.zeros(T, bool)
    gap = max(1, int(round(MIN_SWING_S * fps)))
    for first, last in contact_runs(c):
        run = slice(first, last + 1)
        w_thr = np.clip(FLOOR_GAIN * np.quantile(omega[run], FLOOR_QUANTILE), *OMEGA_RANGE)
        a_thr = np.clip(FLOOR_GAIN * np.quantile(acc_n[run], FLOOR_QUANTILE), *ACC_RANGE)
        low[run] = (omega[run] <= w_thr) & (acc_n[run] <= a_thr)
        idx = first + np.flatnonzero(low[first : last + 1])
        for k0, k1 in zip(idx[:-1], idx[1:], strict=True):
            if 1 < k1 - k0 <= gap:
                low[k0:k1] = True
    for first, last in contact_runs(low):
        if last - first + 1 < MIN_STILL_FRAMES:
            low[first : last + 1] = False
    return low


def foot_odometry(acc: np.ndarray, ori: np.ndarray, contact: np.ndarray, fps: float
                  ) -> FootOdometry:
    """One foot's odometry from its IMU's free acceleration (T, 3, world), orientation (T, 4)
    and its insole contact (T,) at `fps`."""
    still = still_frames(acc, ori, contact, fps)
    a = np.asarray(acc, dtype=np.float64)
    c = np.asarray(contact, dtype=np.float64) > 0.5
    vel, swings = zupt_velocity(a, still, fps)
    pos = positions(vel, fps)
    reliable = still.copy()
    strides = []
    for sw in swings:
        start, end = sw.first - 1, sw.last + 1
        disp = pos[end, :2] - pos[start, :2]
        airborne = not c[sw.first : sw.last + 1].all()
        peak = float(np.linalg.norm(a[sw.first : sw.last + 1], axis=-1).max())
        ok = ((end - start) / fps <= MAX_SWING_S and sw.drift_mps <= MAX_DRIFT_MPS
              and float(np.linalg.norm(disp)) <= MAX_STRIDE_M
              and (not airborne or peak >= MIN_SWING_ACC_MPS2))
        reliable[sw.first : sw.last + 1] = ok
        strides.append(Stride(start, end, disp, ok))
    idx = np.flatnonzero(still)
    partial = []
    T = still.shape[0]
    if idx.size:  # movement before the first / after the last still frame, when short
        for start, end in ((0, int(idx[0])), (int(idx[-1]), T - 1)):
            if end == start:
                continue
            ok = (end - start) / fps <= MAX_EDGE_S
            reliable[start:end + 1] |= ok
            partial.append(Stride(start, end, pos[end, :2] - pos[start, :2], ok))
    return FootOdometry(still=still, velocity=vel, position=pos, reliable=reliable,
                        strides=tuple(strides), partial=tuple(partial))


def session_odometry(session, use_insoles: bool = True
                     ) -> tuple[FootOdometry | None, FootOdometry | None]:
    """Both feet's odometry from a services.sensors.format.Session (left, right); None for a
    foot whose IMU the metadata marks synthetic (modelled, not measured). Without
    `use_insoles` stillness comes from the foot IMUs alone (contact taken as always)."""
    out: list[FootOdometry | None] = []
    for side, (k, name) in enumerate(zip(FOOT_SENSORS, FOOT_DEVICES, strict=True)):
        device = session.meta.devices.get(name) or {}
        if device.get("synthetic"):
            out.append(None)
            continue
        contact = session.insole_contact[:, side] if use_insoles else np.ones(session.num_frames)
        out.append(foot_odometry(session.imu_acc[:, k], session.imu_ori[:, k], contact,
                                 session.fps))
    return out[0], out[1]
