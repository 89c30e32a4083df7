"""Calibration of a raw recording into a session v1 (60 Hz, body frames), with its quality.

1. Clocks: `align` (timestamps, or a stomp / jump as the sync event; an insole without an IMU
   of its own by the stomp in its force against its foot IMU's impacts, `align.insole_clock`);
   every device resampled onto the 60 Hz grid they all cover.
2. Orientation: the device's own quaternion where it gives one, else VQF (Laidig & Seel 2023,
   the `vqf` package, offline 6D, 9D with a magnetometer) from gyroscope and accelerometer,
   each gyroscope interval turned by its mean rate so that orientations fall on their
   timestamps (VQF integrates a sample over the interval that ends at it).
   Each device's earth frame has its own unknown heading. The filter takes its vertical from
   the accelerometer averaged over seconds, which the body's own speeding up and slowing
   down tilts (0 → 1.2 m/s over a second leans it by about 2°, the same way on every
   device). So VQF runs twice: the second time on the accelerometer less the body's walking
   acceleration (`_walking_acc`: the feet's ZUPT velocities from the first pass, averaged
   over about a stride, each device's share turned into its sensor frame).
3. Still standing: the first STILL_MIN_S with every IMU at rest. The subject stands in the
   standing pose (STANDING: forearms hanging by the sides, feet parallel, toes out 6°, the
   pose of the training data's standing), facing where they then walk. Gravity fixes each
   sensor's tilt on its segment; D(t) = q(t)·q_stand⁻¹ is the device's rotation since then.
4. Heading of each device's earth frame (α) from the first straight walking stretch
   (WALK_S from the first swing): foot IMUs by the stride direction (the reliable strides of
   `odometry.foot_odometry`: free acceleration integrated between zero-velocity phases, the
   insole contact marking them; gaitmap practice), wrist IMUs by the arm-swing axis (the
   principal horizontal axis of the forearm's angular velocity, lateral; forward is where the
   forearm, hanging while standing, leans on average in walking: the elbow flexes forward).
   The walking direction is world +x.
   Segment orientation: Rz(−α)·D(t)·Rz(α)·STANDING; free acceleration: Rz(−α)·(q·a) − g at
   the device's rate, band-limited like the training data's (`align.band`).
5. Insoles: cells → force (Σ p·A) and CoP (the force-weighted cell centre), or the insole
   software's own force and CoP; one scale so that the two insoles carry the body weight in
   the still standing.
Quality (`meta.devices[...]["calibration"]`): per IMU the gravity-axis angle (accelerometer
vs the filter's vertical while standing) and the heading spread (stride-to-stride directions
for feet, the arm-swing axis's minor / major spread for wrists), per insole the body-weight
ratio in single support and its quiet-stance share, per device the clock offset and drift
(for an insole aligned by its force, the events paired and their lag spread),
and `warnings` where a residual is past `quality.LIMITS`.
A recording without a still period, a walking stretch, a sync event (independent clocks) or
any device is refused with an error naming what is missing.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from scipy.ndimage import uniform_filter1d

from services.body import rotations as rot
from services.sensors.devices import align as al
from services.sensors.devices.quality import warnings as quality_warnings
from services.sensors.devices.raw import (
    IMU_LOCATIONS,
    INSOLE_LOCATIONS,
    DeviceImportError,
    ImuStream,
    InsoleStream,
    RawRecording,
)
from services.sensors.format import Session, SessionMeta, Subject
from services.sensors.insole import derive_contact
from services.sensors.odometry import FootOdometry, foot_odometry
from services.signals import GRAVITY


@dataclass
class Calibrated:
    """A calibrated recording: the session, the reference-clock time of its frame 0, and the
    calibration quality by device (also in session.meta.devices[…]["calibration"])."""

    session: Session
    t0: float
    quality: dict[str, dict[str, Any]]


STANDING = {  # segment orientation (w, x, y, z) in the standing pose, facing +x
    "left_wrist": (0.75092, -0.65335, -0.06032, -0.0749),
    "right_wrist": (0.75092, 0.65335, -0.06032, 0.0749),
    "left_foot": (0.99863, 0.0, 0.0, 0.05234),
    "right_foot": (0.99863, 0.0, 0.0, -0.05234),
}
STILL_GYRO, STILL_ACC = 0.2, 0.8  # rad/s, m/s² from g: at rest
STILL_MIN_S = 1.0
SWING_GYRO = 2.0  # rad/s of a foot: walking has started
WALK_S = 5.0
MIN_STRIDE_M = 0.2
PROGRESSION_S = 1.0  # the body's walking velocity: the feet's mean over about a stride


def vqf_orientation(gyro: np.ndarray, acc: np.ndarray, dt: float,
                    mag: np.ndarray | None = None) -> np.ndarray:
    """Orientation (N, 4) at the sample times, sensor → an earth frame with z up, by offline
    VQF (default parameters) from gyroscope (rad/s) and accelerometer (m/s²) sampled every
    dt s."""
    from vqf import offlineVQF

    # VQF turns each gyroscope sample through the interval that ends at it; a sample is the
    # rate at its time, so it gets the interval's mean rate (the plain samples would put every
    # orientation half a sample ahead: 5 ms at 100 Hz, ~0.7° on a swinging limb)
    gyro = np.concatenate([gyro[:1], 0.5 * (gyro[1:] + gyro[:-1])])
    out = offlineVQF(np.ascontiguousarray(gyro, dtype=float),
                     np.ascontiguousarray(acc, dtype=float),
                     None if mag is None else np.ascontiguousarray(mag, dtype=float), dt)
    return out["quat9D" if mag is not None else "quat6D"]


def _orientation(s: ImuStream, body_acc: np.ndarray | None = None) -> np.ndarray:
    """The device's own orientation, else VQF's; `body_acc` (N, 3: the body's walking
    acceleration in the sensor frame) is taken off the accelerometer first."""
    if s.quat is not None:
        return rot.quat_normalize(s.quat)
    acc = s.acc if body_acc is None else s.acc - body_acc
    return vqf_orientation(s.gyro, acc, float(np.median(np.diff(s.time))), s.mag)


def _runs(mask: np.ndarray) -> list[tuple[int, int]]:
    d = np.diff(np.concatenate([[0], mask.astype(int), [0]]))
    return list(zip(np.flatnonzero(d == 1), np.flatnonzero(d == -1), strict=True))


def mean_quat(q: np.ndarray) -> np.ndarray:
    q = q * np.where(q @ q[0] < 0, -1.0, 1.0)[:, None]
    return rot.quat_normalize(q.mean(0))


def foot_heading(odo: FootOdometry, walk: slice) -> tuple[float, float, int]:
    """(α, spread deg, strides) of a foot IMU: the directions of its reliable strides in the
    walking stretch, in its earth frame (also the gaitmap recording's feet, lab.gaitmap)."""
    d = np.array([s.displacement for s in odo.reliable_strides if walk.start <= s.start
                  and s.end < walk.stop and s.length_m > MIN_STRIDE_M]).reshape(-1, 2)
    if len(d) < 2:
        raise DeviceImportError("fewer than two strides in the first walking stretch")
    z = np.average(np.exp(1j * np.arctan2(d[:, 1], d[:, 0])), weights=np.hypot(*d.T))
    spread = math.degrees(math.sqrt(max(-2.0 * math.log(max(abs(z), 1e-12)), 0.0)))
    return float(np.angle(z)), spread, len(d)


def gravity_axis_deg(down: np.ndarray, q_stand: np.ndarray) -> float:
    """Angle (deg) between gravity as the accelerometer reads it while standing (`down`, sensor
    frame, any length) and as the orientation filter's standing orientation q_stand puts it:
    the calibration's gravity-axis residual (also the gaitmap recording's feet, lab.gaitmap)."""
    g_filter = rot.quat_apply(rot.quat_conj(q_stand), np.array([0.0, 0.0, -1.0]))
    return math.degrees(math.acos(np.clip(down @ g_filter / np.linalg.norm(down), -1, 1)))


def segment_orientation(q: np.ndarray, q_stand: np.ndarray, alpha: float, loc: str
                        ) -> np.ndarray:
    """Segment orientation (T, 4) of the IMU at `loc` from its orientation q (T, 4) in its
    earth frame, its standing orientation q_stand and the heading α of the walking direction
    in that frame: Rz(−α)·q·q_stand⁻¹·Rz(α)·STANDING[loc] (the walking direction is +x)."""
    h = rot.quat_about_z(np.array(alpha))
    d = rot.quat_mul(q, rot.quat_conj(q_stand))
    seg = rot.quat_mul(rot.quat_mul(rot.quat_conj(h), d), h)
    return rot.quat_normalize(rot.quat_mul(seg, np.broadcast_to(STANDING[loc], seg.shape)))


def _wrist_heading(q: np.ndarray, gyro: np.ndarray, down: np.ndarray, walk: slice
                   ) -> tuple[float, float]:
    """(α, spread deg) of a wrist IMU: the forearm's swing axis is the lateral one; forward is
    where the hanging forearm (`down`, sensor frame, from standing) leans on average while
    walking (the elbow flexes forward)."""
    w = rot.quat_apply(q, gyro)[walk, :2]
    vals, vecs = np.linalg.eigh(np.cov(w.T))
    lateral = vecs[:, 1]
    fwd = np.array([lateral[1], -lateral[0]])  # lateral × z
    lean = rot.quat_apply(q[walk], np.broadcast_to(down, (len(w), 3)))[:, :2].mean(0)
    if fwd @ lean < 0:
        fwd = -fwd
    spread = math.degrees(math.atan(math.sqrt(max(vals[0], 0.0) / max(vals[1], 1e-12))))
    return math.atan2(fwd[1], fwd[0]), spread


@dataclass
class _Rec:
    """A recording on the reference clock: clocks, per-IMU reference times, the 60 Hz grid,
    accelerometer and gyroscope on it, and each IMU's downward axis while standing."""

    clocks: dict[str, al.Clock]
    dev_of: dict[str, str]
    imus: dict[str, ImuStream]
    ref_t: dict[str, np.ndarray]
    ins_t: dict[str, np.ndarray]
    t: np.ndarray
    acc: dict[str, np.ndarray]
    gyro: dict[str, np.ndarray]
    down: dict[str, np.ndarray] = field(default_factory=dict)


@dataclass
class _Imu:
    """One IMU on the grid, in its device's earth frame: orientation, band-limited free
    acceleration, the heading α of the walking direction and its spread (deg)."""

    q: np.ndarray
    free: np.ndarray
    alpha: float
    spread: float
    odometry: FootOdometry | None = None


def _track(raw: RawRecording, rec: _Rec, q_dev: dict[str, np.ndarray], walk: slice,
           contact: np.ndarray) -> dict[str, _Imu]:
    """Each IMU's orientation and free acceleration on the grid and its heading."""
    out = {}
    for k, loc in enumerate(IMU_LOCATIONS):
        q = al.slerp(rec.ref_t[loc], q_dev[loc], rec.t)
        a = rot.quat_apply(q_dev[loc], rec.imus[loc].acc)
        a[:, 2] -= GRAVITY
        free = al.band(rec.ref_t[loc], a, rec.t)
        try:
            if k >= 2:
                odo = foot_odometry(free, q, contact[:, k - 2], al.FPS)
                alpha, spread, _ = foot_heading(odo, walk)
                out[loc] = _Imu(q, free, alpha, spread, odo)
            else:
                alpha, spread = _wrist_heading(q, rec.gyro[loc], rec.down[loc], walk)
                out[loc] = _Imu(q, free, alpha, spread)
        except DeviceImportError as e:
            raise DeviceImportError(f"{raw.source}: {loc}: cannot find its heading ({e}); "
                                    "walk straight for a few steps after standing") from None
    return out


def _walking_acc(imus: dict[str, _Imu]) -> np.ndarray:
    """The body's walking acceleration (T, 3; world, walking direction +x, horizontal): the
    mean of the feet's ZUPT velocities over about a stride is the body's velocity."""
    vel = []
    for loc in IMU_LOCATIONS[2:]:
        o = imus[loc].odometry
        steps = np.zeros(len(o.velocity), bool)  # reliable steps only: not a stomp or a shuffle
        for s in o.reliable_strides:
            steps[s.start:s.end + 1] |= s.length_m > MIN_STRIDE_M
        v = np.where(steps[:, None], o.velocity, 0.0)
        h = rot.quat_about_z(np.full(len(v), -imus[loc].alpha))
        vel.append(rot.quat_apply(h, v))
    v = np.mean(vel, axis=0)
    v[:, 2] = 0.0
    v = uniform_filter1d(v, max(1, round(PROGRESSION_S * al.FPS)), axis=0, mode="nearest")
    return np.gradient(v, 1.0 / al.FPS, axis=0)


def _resample(raw: RawRecording) -> _Rec:
    dev_of = al.device_clocks(raw)
    imus = {loc: raw.imu(loc) for loc in IMU_LOCATIONS}
    clocks = al.align(raw, {dev_of[loc]: (s.time, s.acc, s.gyro) for loc, s in imus.items()})
    for side, s in raw.insoles.items():
        if not raw.shared_clock and s.imu is None:  # tied to its foot IMU by the force
            foot, k = f"{side}_foot", INSOLE_LOCATIONS.index(side)
            imu, clock = imus[foot], clocks[dev_of[foot]]
            impacts = al.tap_times(imu.time, imu.acc, imu.gyro, al.TAP_THRESHOLD[2 + k])
            clocks[f"{side}_insole"] = al.insole_clock(
                f"{raw.source}: {side} insole", s.time, _raw_force(s)[0],
                list(clock.to_reference(np.array(impacts))), foot)
    ref_t = {loc: clocks[dev_of[loc]].to_reference(s.time) for loc, s in imus.items()}
    ins_t = {k: clocks[f"{k}_insole"].to_reference(s.time) if f"{k}_insole" in clocks
             else s.time for k, s in raw.insoles.items()}
    t = al.grid([(x[0], x[-1]) for x in (*ref_t.values(), *ins_t.values())])
    return _Rec(clocks, dev_of, imus, ref_t, ins_t, t,
                {loc: al.linear(ref_t[loc], s.acc, t) for loc, s in imus.items()},
                {loc: al.linear(ref_t[loc], s.gyro, t) for loc, s in imus.items()})


def still_and_walk(source: str, acc: dict[str, np.ndarray], gyro: dict[str, np.ndarray],
                   min_still_s: float = STILL_MIN_S) -> tuple[tuple[int, int], slice]:
    """The first still standing of at least min_still_s (frames) and the walking stretch
    after it, from every IMU's accelerometer (m/s²) and gyroscope (rad/s) on the 60 Hz grid
    by location (the feet: `*_foot`; also the gaitmap recording's feet, lab.gaitmap)."""
    n = len(next(iter(gyro.values())))
    rest = np.ones(n, bool)
    for loc in gyro:
        rest &= (np.linalg.norm(gyro[loc], axis=1) < STILL_GYRO) & (
            np.abs(np.linalg.norm(acc[loc], axis=1) - GRAVITY) < STILL_ACC)
    still = next(((a, e) for a, e in _runs(rest) if (e - a) / al.FPS >= min_still_s), None)
    if still is None:
        raise DeviceImportError(f"{source}: no still standing period of {min_still_s:g} s "
                                "with every device at rest; stand still for a few seconds "
                                "before walking")
    sa, se = still
    feet = np.maximum.reduce([np.linalg.norm(gyro[k], axis=1) for k in gyro
                              if k.endswith("_foot")])
    moving = np.flatnonzero(feet[se:] > SWING_GYRO)
    if not moving.size or n - (se + moving[0]) < 2 * al.FPS:
        raise DeviceImportError(f"{source}: no walking after the still period; walk "
                                "straight for a few steps after standing still")
    w0 = max(se, se + moving[0] - int(0.5 * al.FPS))
    return (int(sa), int(se)), slice(w0, min(n, w0 + int(WALK_S * al.FPS)))


def calibrate(raw: RawRecording) -> Calibrated:
    """The session v1 of a raw recording (see the module docstring)."""
    raw.check()
    rec = _resample(raw)
    (sa, se), walk = still_and_walk(raw.source, rec.acc, rec.gyro)
    grf, cop, quality = _insoles(raw, rec.ins_t, rec.t, (sa, se))
    contact = derive_contact(grf, raw.mass_kg) > 0.5
    for loc in IMU_LOCATIONS:
        g = rec.acc[loc][sa:se].mean(0)
        rec.down[loc] = -g / np.linalg.norm(g)
    q_dev = {loc: _orientation(s) for loc, s in rec.imus.items()}
    imus = _track(raw, rec, q_dev, walk, contact)
    body = _walking_acc(imus)  # a second filter pass without it (module docstring, 2)
    for loc, s in rec.imus.items():
        earth = rot.quat_apply(rot.quat_about_z(np.full(len(s.time), imus[loc].alpha)),
                               al.linear(rec.t, body, rec.ref_t[loc]))
        q_dev[loc] = _orientation(s, rot.quat_apply(rot.quat_conj(q_dev[loc]), earth))
    imus = _track(raw, rec, q_dev, walk, contact)
    ori = np.zeros((len(rec.t), 4, 4))
    free = np.zeros((len(rec.t), 4, 3))
    for k, loc in enumerate(IMU_LOCATIONS):
        m = imus[loc]
        q_stand = mean_quat(m.q[sa:se])
        tilt = gravity_axis_deg(rec.down[loc], q_stand)
        ori[:, k] = segment_orientation(m.q, q_stand, m.alpha, loc)
        free[:, k] = rot.quat_apply(rot.quat_about_z(np.array(-m.alpha)), m.free)
        quality[loc] = {"gravity_axis_deg": round(tilt, 3), "heading_spread_deg":
                        round(m.spread, 3), "heading_deg": round(math.degrees(m.alpha), 2)}
    session = _session(raw, rec.t, ori, free, grf, cop, quality, rec.clocks, rec.dev_of,
                       (sa, se), walk)
    return Calibrated(session, float(rec.t[0]), {k: v["calibration"] for k, v in
                                                 session.meta.devices.items()})


def _raw_force(s: InsoleStream) -> tuple[np.ndarray, np.ndarray]:
    """An insole's total force (N, up to its unknown gain) and CoP, on its own samples."""
    if s.force is not None and s.cop is not None:  # the insole software's own
        return np.clip(s.force, 0.0, None), s.cop
    cell_f = np.clip(s.pressure, 0.0, None) * 1000.0 * s.cells[:, 2]  # N
    f = cell_f.sum(1)
    return f, np.where(f[:, None] > 1e-9,
                       cell_f @ s.cells[:, :2] / np.maximum(f, 1e-9)[:, None], 0.0)


def _insoles(raw: RawRecording, ins_t: dict[str, np.ndarray], t: np.ndarray,
             still: tuple[int, int]) -> tuple[np.ndarray, np.ndarray, dict[str, Any]]:
    forces, cops = [], []
    for side in INSOLE_LOCATIONS:
        f, c = _raw_force(raw.insoles[side])
        forces.append(np.interp(t, ins_t[side], f))
        cops.append(al.linear(ins_t[side], c, t))
    raw_f = np.stack(forces, 1)
    bw = raw.mass_kg * GRAVITY
    stand = raw_f[still[0]:still[1]].sum(1).mean()
    if stand < 0.05 * bw:
        raise DeviceImportError(f"{raw.source}: the insoles read {stand:.1f} (raw units) in "
                                "the still standing, nothing to scale against the body "
                                "weight; check the pressure units and the cell map")
    grf = raw_f * (bw / stand)
    contact = derive_contact(grf, raw.mass_kg) > 0.5
    quality = {}
    for k, side in enumerate(INSOLE_LOCATIONS):
        single = contact[:, k] & ~contact[:, 1 - k]
        ratio = float(grf[single, k].mean() / bw) if single.any() else None
        quality[f"{side}_insole"] = {
            "scale": round(float(bw / stand), 6),
            "body_weight_ratio_single_support": None if ratio is None else round(ratio, 3),
            "quiet_stance_share": round(float(grf[still[0]:still[1], k].mean() / bw), 3)}
    cop = np.stack(cops, 1)
    cop[~contact] = 0.0
    return grf, cop, quality


def _session(raw: RawRecording, t: np.ndarray, ori: np.ndarray, free: np.ndarray,
             grf: np.ndarray, cop: np.ndarray, quality: dict[str, Any],
             clocks: dict[str, al.Clock], dev_of: dict[str, str], still: tuple[int, int],
             walk: slice) -> Session:
    devices: dict[str, dict[str, Any]] = {}
    for loc in (*IMU_LOCATIONS, *INSOLE_LOCATIONS):
        dev = dev_of.get(loc, f"{loc}_insole")
        clock = clocks.get(dev, al.Clock())
        desc = raw.devices.get(loc if loc in IMU_LOCATIONS else f"{loc}_insole", {})
        q = quality.get(loc if loc in IMU_LOCATIONS else f"{loc}_insole", {})
        cal = {**q, "clock_offset_s": round(clock.offset_s, 6),
               "clock_drift_ppm": round(1e6 * clock.drift, 2), "clock_method": clock.method}
        if clock.events is not None:
            cal |= {"clock_events": clock.events, "clock_spread_ms": clock.spread_ms}
        if found := quality_warnings(cal):
            cal["warnings"] = found
        devices[loc] = {**desc, "calibration": cal}
    notes = (f"calibrated from raw devices ({raw.source}): still standing "
             f"{still[0] / al.FPS:.2f}–{still[1] / al.FPS:.2f} s, heading from "
             f"{walk.start / al.FPS:.2f}–{walk.stop / al.FPS:.2f} s; session time 0 = "
             f"{t[0]:.4f} s on the reference clock")
    meta = SessionMeta(subject=Subject(height_m=raw.height_m, mass_kg=raw.mass_kg),
                       sample_rate_hz=al.FPS, devices=devices, notes=notes)
    return Session(time=t - t[0], imu_ori=ori, imu_acc=free, insole_grf=grf, insole_cop=cop,
                   insole_contact=derive_contact(grf, raw.mass_kg), meta=meta)
