"""Raw device recordings made from the project's own synthetic motion: what two watches and two
pressure insoles (each with its IMU) would record of a Motion, for fixtures and the calibration
acceptance test.

Each device is strapped on with a mount rotation (sensor frame in the segment frame; random up
to 180° about any axis by default), samples on its own clock (t_device = (1 + drift)·t + offset)
at its own rate, and records the specific force (free acceleration + gravity) and angular rate
in its sensor frame; insoles record pressure cells (a regular grid over the sole, the force
splatted bilinearly onto the four cells around the CoP, so the cells' sum and centroid are the
motion's vGRF and CoP) times an unknown gain. Sync taps — a short vertical acceleration
transient with no net velocity change on every IMU and a force transient on both insoles — at
the times `taps` (s; while the subject stands) give the clocks common events. The left
insole's clock is the true one.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from services.body import rotations as rot
from services.body.skeleton import SENSOR_POINTS, SENSOR_SEGMENTS
from services.motion.clip import Motion
from services.sensors.devices.raw import (
    IMU_LOCATIONS,
    INSOLE_LOCATIONS,
    ImuStream,
    InsoleStream,
    RawRecording,
)
from services.sensors.synth import clean_signals, foot_length
from services.signals import GRAVITY

TAP_WIDTH_S = 0.025  # s: a stomp felt through the body lasts tens of milliseconds
TAP_ACC = (8.0, 8.0, 40.0, 40.0)  # m/s² peak, wrists and feet
TAP_FORCE_BW = 0.6  # insole force transient, body weights
GRID = (8, 4)  # cell rows (heel → toe) × columns (medial → lateral)


@dataclass
class Simulated:
    """A simulated recording with what the calibration should find again."""

    raw: RawRecording
    mounts: dict[str, np.ndarray]  # location → mount quaternion (sensor in segment)
    offsets: dict[str, float]  # device → clock offset, s
    drifts: dict[str, float]  # device → clock drift (fraction)
    gain: float  # insole pressure gain
    rates: dict[str, float]


def _random_rotation(rng: np.random.Generator, max_deg: float) -> np.ndarray:
    axis = rng.normal(size=3)
    return rot.axis_angle_to_quat(axis / np.linalg.norm(axis)
                                  * np.radians(rng.uniform(0.0, max_deg)))


def cell_grid(foot_length_m: float, grid: tuple[int, int] = GRID) -> np.ndarray:
    """A regular cell map (K, 3: x, y m, area m²) over the sole: heel at −0.25 L, toes at
    0.8 L, from 4 cm medial to 6 cm lateral."""
    rows, cols = grid
    xs = np.linspace(-0.25, 0.8, rows) * foot_length_m
    ys = np.linspace(-0.04, 0.06, cols)
    area = (xs[1] - xs[0]) * (ys[1] - ys[0])
    return np.array([(x, y, area) for x in xs for y in ys])


def _splat(force: np.ndarray, cop: np.ndarray, cells: np.ndarray, grid: tuple[int, int]
           ) -> np.ndarray:
    """Per-cell forces (N, K) whose sum is `force` and centroid `cop` (clamped to the grid)."""
    rows, cols = grid
    xs, ys = cells[::cols, 0], cells[:cols, 1]
    fx = np.clip(np.interp(cop[:, 0], xs, np.arange(rows)), 0, rows - 1 - 1e-9)
    fy = np.clip(np.interp(cop[:, 1], ys, np.arange(cols)), 0, cols - 1 - 1e-9)
    i, j = np.floor(fx).astype(int), np.floor(fy).astype(int)
    u, v = fx - i, fy - j
    out = np.zeros((len(force), rows * cols))
    n = np.arange(len(force))
    for di, dj, w in ((0, 0, (1 - u) * (1 - v)), (1, 0, u * (1 - v)), (0, 1, (1 - u) * v),
                      (1, 1, u * v)):
        np.add.at(out, (n, (i + di) * cols + j + dj), force * w)
    return out


def _tap(t: np.ndarray, t0: float) -> np.ndarray:
    """Unit-peak transient with zero integral and zero first moment (a Ricker wavelet)."""
    x = (t - t0) / TAP_WIDTH_S
    return (1.0 - 2.0 * x ** 2) * np.exp(-x ** 2)


def simulate(motion: Motion, rng: np.random.Generator, *, max_mount_deg: float = 180.0,
             max_offset_s: float = 2.0, max_drift: float = 100e-6,
             taps: tuple[float, ...] = (1.0,),
             imu_rate: float = 100.0, insole_rate: float = 100.0,
             gain: float | None = None, grid: tuple[int, int] = GRID) -> Simulated:
    """The raw recording of `motion` (see the module docstring); the motion should be sampled
    well above the device rates (≥ 200 Hz) since devices sample it by interpolation."""
    fps = float(motion.fps)
    pos, glob = motion.global_pose()
    arrays, _ = clean_signals(motion)
    seg_q = glob[:, list(SENSOR_SEGMENTS)]
    point = pos[:, list(SENSOR_POINTS)]
    vel = np.gradient(point, 1.0 / fps, axis=0)
    free_acc = np.gradient(vel, 1.0 / fps, axis=0)
    omega_world = rot.angular_velocity(seg_q, fps)
    T = motion.num_frames
    t_motion = np.arange(T) / fps
    gain = float(rng.uniform(0.7, 1.3)) if gain is None else gain
    cells = cell_grid(foot_length(motion.skeleton), grid)
    bw = motion.mass_kg * GRAVITY
    mounts, offsets, drifts, rates = {}, {}, {}, {}
    imus: dict[str, ImuStream] = {}
    insoles: dict[str, InsoleStream] = {}
    for k, loc in enumerate(IMU_LOCATIONS):
        device = loc if k < 2 else f"{INSOLE_LOCATIONS[k - 2]}_insole"
        ref = device == "left_insole"
        offsets[device] = 0.0 if ref else float(rng.uniform(-max_offset_s, max_offset_s))
        drifts[device] = 0.0 if ref else float(rng.uniform(-max_drift, max_drift))
        rate = imu_rate if k < 2 else insole_rate
        rates[device] = rate
        start = float(rng.uniform(0.0, 0.2))  # each device switched on at its own moment
        t_true = np.arange(start, t_motion[-1], 1.0 / (rate * (1 + drifts[device])))
        t_dev = (1 + drifts[device]) * t_true + offsets[device]
        mounts[loc] = _random_rotation(rng, max_mount_deg)
        f = t_true * fps
        i0 = np.clip(np.floor(f).astype(int), 0, T - 2)
        w = (f - i0)[:, None]
        q_seg = rot.quat_normalize(rot.quat_slerp(seg_q[i0, k], seg_q[i0 + 1, k], w[:, 0]))
        q_s = rot.quat_mul(q_seg, np.broadcast_to(mounts[loc], q_seg.shape))
        a = free_acc[i0, k] * (1 - w) + free_acc[i0 + 1, k] * w
        a[:, 2] += GRAVITY + TAP_ACC[k] * sum(_tap(t_true, x) for x in taps)
        om = omega_world[i0, k] * (1 - w) + omega_world[i0 + 1, k] * w
        inv = rot.quat_conj(q_s)
        imu = ImuStream(time=t_dev, acc=rot.quat_apply(inv, a), gyro=rot.quat_apply(inv, om),
                        source=f"simulated {device}")
        if k < 2:
            imus[loc] = imu
            continue
        side = k - 2
        force = np.interp(t_true, t_motion, arrays["insole_grf"][:, side])
        force = force + TAP_FORCE_BW * bw * np.clip(sum(_tap(t_true, x) for x in taps), 0,
                                                    None)
        cop = np.stack([np.interp(t_true, t_motion, arrays["insole_cop"][:, side, c])
                        for c in range(2)], 1)
        pressure = _splat(force, cop, cells, grid) / cells[:, 2] / 1000.0 * gain  # kPa
        insoles[INSOLE_LOCATIONS[side]] = InsoleStream(time=t_dev, pressure=pressure,
                                                       cells=cells, imu=imu,
                                                       source=f"simulated {device}")
    raw = RawRecording(imus=imus, insoles=insoles, height_m=motion.height_m,
                       mass_kg=motion.mass_kg, source="simulated recording")
    return Simulated(raw=raw, mounts=mounts, offsets=offsets, drifts=drifts, gain=gain,
                     rates=rates)
