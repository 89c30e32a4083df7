"""gaitmap's example data as a session: its real foot IMUs (instep, 204.8 Hz) calibrated on the
first still period, their orientation by VQF (as raw device recordings: devices.calibrate),
and zero-velocity-updated foot paths; insoles modelled from the foot gyro events
(`gyro_events`) with body weight shared by a linear transfer in double support; SYNTHETIC
wrists from the upper-body model on a pelvis between the foot paths; truth from its foot
markers (100 Hz) and hand-labelled events. The example data carries no subject: height and
mass default to GAITMAP_SUBJECT.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np
from scipy.signal import find_peaks

from services.analysis.events import SIDES, SideEvents, contact_from_events
from services.body import rotations as rot
from services.body.skeleton import NUM_JOINTS, Skeleton
from services.lab.contact import STILL_S
from services.lab.geometry import ELBOW, EX, EZ, WRIST
from services.lab.recording import IC, TO, LabImportError
from services.lab.segments import TRUNK_LEAN_RAD
from services.lab.session import FPS, _Frames
from services.motion.upper_body import upper_body
from services.sensors.format import Session, SessionMeta, Subject
from services.sensors.odometry import positions, zupt_velocity
from services.sensors.synth import insole_cop
from services.signals import GRAVITY, contact_runs, lowpass, second_difference

GAITMAP_IMU_RATE = 204.8
GAITMAP_MOCAP_RATE = 100.0
GAITMAP_SUBJECT = (1.75, 75.0)  # the example data carries no subject; documented defaults
STILL_GYRO_DPS = 20.0  # a foot whose gyro reads below this (deg/s) for STILL_S is standing
SWING_PEAK_DPS = 150.0  # swing: the toes-up rotation about the foot's y axis exceeds this
IMU_LOWPASS_HZ = 8.0
FOOT_ARM_GAIN = 0.45  # rad of shoulder flexion per metre the opposite foot is ahead


def _read_csv_table(path: Path, header_rows: int) -> np.ndarray:
    if not path.is_file():
        raise LabImportError(f"{path}: no such file")
    try:
        return np.genfromtxt(path, delimiter=",", skip_header=header_rows)
    except ValueError as e:
        raise LabImportError(f"{path}: unreadable CSV ({e})") from None


def _stills(gyro_dps: np.ndarray, rate: float) -> np.ndarray:
    """Frames (T,) where the foot stands still: gyro norm below STILL_GYRO_DPS for STILL_S."""
    low = np.linalg.norm(gyro_dps, axis=-1) < STILL_GYRO_DPS
    out = np.zeros_like(low)
    for a, e in contact_runs(low):
        if (e - a + 1) / rate >= STILL_S:
            out[a:e + 1] = True
    return out


def gyro_events(gyro_dps: np.ndarray, rate: float) -> SideEvents:
    """Toe off and initial contact of one foot from its gyroscope (deg/s, foot frame: x toward
    the toes, y left): each swing is a toes-up rotation (ω_y below −SWING_PEAK_DPS); toe off is
    the last upward zero crossing of ω_y before it, initial contact the first after it."""
    wy = gyro_dps[:, 1]
    peaks, _ = find_peaks(-wy, height=SWING_PEAK_DPS, distance=max(1, int(0.5 * rate)))
    ic, to = [], []
    for p in peaks:
        before = np.flatnonzero(wy[:p] > 0)
        after = np.flatnonzero(wy[p:] > 0)
        if before.size and after.size:
            k = before[-1]
            to.append((k + wy[k] / (wy[k] - wy[k + 1])) / rate)
            k = p + after[0] - 1
            ic.append((k + wy[k] / (wy[k] - wy[k + 1])) / rate)
    return SideEvents(np.asarray(ic), np.asarray(to))


def _strapdown(acc: np.ndarray, gyro_dps: np.ndarray, rate: float, q0: np.ndarray,
               first: tuple[int, int], still: np.ndarray
               ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Orientation (T, 4) of the sensor in the world (VQF, the raw-device path's filter,
    turned so that the first still period `first` reads q0), free acceleration (T, 3) and a
    zero-velocity-updated position (T, 3) with the velocity drift of each movement removed
    linearly (services.sensors.odometry.zupt_velocity)."""
    from services.sensors.devices.calibrate import vqf_orientation

    q = vqf_orientation(np.radians(gyro_dps), acc, 1.0 / rate)
    w = q[first[0]:first[1] + 1]
    w = w * np.where(w @ w[0] < 0, -1.0, 1.0)[:, None]
    q_still = rot.quat_normalize(w.mean(0))
    q = rot.quat_normalize(rot.quat_mul(np.broadcast_to(
        rot.quat_mul(q0, rot.quat_conj(q_still)), q.shape), q))
    free = rot.quat_apply(q, acc) - GRAVITY * EZ
    vel, _ = zupt_velocity(free, still, rate)
    return q, free, positions(vel, rate)


def _calibrated_foot(acc: np.ndarray, gyr: np.ndarray, r: float, toe: np.ndarray,
                     heel: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """One foot IMU calibrated on its first still period: the segment orientation, the free
    acceleration and the zero-velocity-updated path (at the IMU rate r). The tilt comes from
    gravity, the heading from the foot markers (heel → toe) over the same still period."""
    still = _stills(gyr, r)
    first = contact_runs(still)[0]
    a0 = acc[first[0]:first[1] + 1].mean(axis=0)
    tilt = rot.quat_between(a0, EZ)
    k = slice(int(first[0] * GAITMAP_MOCAP_RATE / r), int(first[1] * GAITMAP_MOCAP_RATE / r)
              + 1)
    fwd = np.nanmean(toe[k] - heel[k], axis=0)
    heading = math.atan2(fwd[1], fwd[0])
    q_h = rot.quat_about_z(np.array(heading))
    # the sensor's forward axis seen in the world after the tilt fix, turned onto `heading`
    x_w = rot.quat_apply(tilt, EX)
    q0 = rot.quat_mul(rot.quat_about_z(np.array(heading - math.atan2(x_w[1], x_w[0]))), tilt)
    q, fa, pos = _strapdown(acc, gyr, r, q0, first, still)
    return rot.quat_mul(rot.quat_mul(q, rot.quat_conj(q0)), q_h), fa, pos


def _labelled_strides(events: np.ndarray, r: float
                      ) -> tuple[list[tuple[float, int, int]], list[tuple[float, float, int]],
                                 dict[str, SideEvents]]:
    """The hand-labelled events (t, side, IC / TO), strides (start, end, side) in s, and the
    events per side."""
    labelled, strides = [], []
    for row in events:
        side = SIDES.index(str(row["foot"]))
        labelled += [(float(row["ic"]) / r, side, IC), (float(row["tc"]) / r, side, TO)]
        strides.append((float(row["start"]) / r, float(row["end"]) / r, side))
    labelled = sorted(set(labelled))
    ev_truth = {side: SideEvents(np.array([t for t, s, k in labelled if s == i and k == IC]),
                                 np.array([t for t, s, k in labelled if s == i and k == TO]))
                for i, side in enumerate(SIDES)}
    return labelled, strides, ev_truth


def _devices() -> dict[str, dict[str, Any]]:
    """The session's devices: the real foot IMUs, the synthetic wrists and insoles."""
    devices: dict[str, dict[str, Any]] = {
        f"{side}_foot": {"model": "gaitmap real foot IMU (instep, 204.8 Hz), calibrated on "
                                  "the first still period", "synthetic": False}
        for side in SIDES}
    for side in SIDES:
        devices[f"{side}_wrist"] = {"model": "SYNTHETIC wrist IMU: no arm data; upper-body "
                                             "model on a pelvis between the IMU foot paths",
                                    "synthetic": True}
        devices[side] = {"model": "SYNTHETIC insole: contact from the foot gyro events, body "
                                  "weight shared by a double-support transfer",
                         "plate_coverage_pct": 0.0}
    return devices


def _with_wrists(skel: Skeleton, feet_pos: list[np.ndarray], feet_q: list[np.ndarray],
                 feet_acc: list[np.ndarray], n: int) -> tuple[np.ndarray, np.ndarray]:
    """imu_ori and imu_acc (n, 4, …) of the session: synthetic wrists, from the upper-body
    model on a pelvis midway between the IMU-only foot paths, beside the real feet."""
    mid = 0.5 * (feet_pos[0] + feet_pos[1])
    mid = lowpass(mid, FPS, 1.0)
    h = [rot.heading_angle(q) for q in feet_q]
    heading = np.unwrap(np.arctan2(np.sin(h[0]) + np.sin(h[1]), np.cos(h[0]) + np.cos(h[1])))
    heading = lowpass(heading, FPS, 1.0)
    root = mid + np.array([0.0, 0.0, skel.rest_root_height])
    local = np.tile(rot.identity_quat((NUM_JOINTS,)), (n, 1, 1))
    local[:, 0] = rot.quat_about_z(heading)
    u = np.stack([np.cos(heading), np.sin(heading), np.zeros(n)], -1)
    ahead = ((feet_pos[1] - feet_pos[0]) * u).sum(-1)  # right foot ahead of the left
    ahead = ahead - ahead.mean()
    zero = np.zeros(n)
    upper_body(local, local[:, 0], heading, {
        "rot": zero, "roll": zero, "tilt": zero, "lean": np.full(n, TRUNK_LEAN_RAD),
        "side_lean": zero, "arm_l": FOOT_ARM_GAIN * ahead, "arm_r": -FOOT_ARM_GAIN * ahead})
    pos_fk, glob = skel.fk(local, root)
    imu_ori = rot.quat_normalize(np.stack([glob[:, ELBOW[0]], glob[:, ELBOW[1]], *feet_q], 1))
    imu_acc = np.stack([second_difference(pos_fk[:, WRIST[0]], FPS),
                        second_difference(pos_fk[:, WRIST[1]], FPS), *feet_acc], 1)
    return imu_ori, imu_acc


def read_gaitmap(folder: str | Path, height_m: float | None = None,
                 mass_kg: float | None = None) -> Session:
    """A session from gaitmap's example data: its real foot IMUs, calibrated, with insoles
    and wrists modelled from them; truth from its foot markers and hand-labelled events.

    Calibration (DESIGN §6): the first still period gives the tilt (gravity) and, from the
    foot markers, the heading; standing is the rest pose, so the foot segment there is its
    heading alone. Orientation: VQF (devices.calibrate.vqf_orientation); free
    acceleration: rotated to the world, gravity removed. Insoles: contact between the gyro
    events (`gyro_events`), body weight shared by a linear transfer in double support, CoP
    rolling heel→toe. Wrists: SYNTHETIC, the upper-body model on a pelvis midway between the
    zero-velocity-updated foot paths. truth_foot_pos (T, 2, 3) marker foot centres (heel, toe,
    5th metatarsal), truth_events, truth_contact, truth_strides (S, 3) [start s, end s, side]
    between the labelled mid-stances.
    """
    folder = Path(folder)
    imu = _read_csv_table(folder / "imu_sample.csv", 2)
    mocap = _read_csv_table(folder / "mocap_sample.csv", 2)
    events = np.genfromtxt(folder / "stride_events_sample.csv", delimiter=",", names=True,
                           dtype=None, encoding=None)
    height, mass = height_m or GAITMAP_SUBJECT[0], mass_kg or GAITMAP_SUBJECT[1]
    r = GAITMAP_IMU_RATE
    acc = np.stack([imu[:, [1, 3, 5]], imu[:, [2, 4, 6]]], 1)  # (T, 2, 3) m/s², with gravity
    gyr = np.stack([imu[:, [7, 9, 11]], imu[:, [8, 10, 12]]], 1)  # deg/s
    markers = {}
    for s, pre in enumerate(("L", "R")):
        cols = {"TOE": 1 + 6 * 0 + 3 * s, "FCC": 7 + 3 * s}
        markers[f"{pre}_TOE"] = mocap[:, cols["TOE"]:cols["TOE"] + 3] / 1000.0
        markers[f"{pre}_FCC"] = mocap[:, cols["FCC"]:cols["FCC"] + 3] / 1000.0
    markers["R_FM5"] = mocap[:, 13:16] / 1000.0
    markers["L_FM5"] = mocap[:, 16:19] / 1000.0
    T = acc.shape[0]
    times = np.arange(T) / r
    t_mc = np.arange(mocap.shape[0]) / GAITMAP_MOCAP_RATE
    skel = Skeleton(height)
    seg_q, free, zupt, ev = [], [], [], {}
    for s, (side, pre) in enumerate(zip(SIDES, ("L", "R"), strict=True)):
        q, fa, pos = _calibrated_foot(acc[:, s], gyr[:, s], r, markers[f"{pre}_TOE"],
                                      markers[f"{pre}_FCC"])
        seg_q.append(q)
        free.append(fa)
        zupt.append(pos)
        ev[side] = gyro_events(gyr[:, s], r)
    contact = contact_from_events(ev, times) > 0.5
    # 60 Hz grid
    n = int(math.floor((T - 1) / r * FPS + 1e-6)) + 1
    fr = _Frames(times=np.arange(n) / FPS, src=np.arange(n) / FPS * r)
    feet_q = [rot.quat_normalize(fr.slerp(q)) for q in seg_q]
    feet_acc = [fr.linear(lowpass(a, r, IMU_LOWPASS_HZ)) for a in free]
    feet_pos = [fr.linear(p) for p in zupt]
    c60 = fr.nearest(contact)
    imu_ori, imu_acc = _with_wrists(skel, feet_pos, feet_q, feet_acc, n)
    grf = _transfer_grf(c60, mass)
    cop = insole_cop(skel, c60, FPS)
    # truth
    foot_mk = np.stack([np.mean([markers[f"{p}_{m}"] for m in ("TOE", "FCC", "FM5")], axis=0)
                        for p in ("L", "R")], 1)
    foot60 = np.stack([np.stack([np.interp(fr.times, t_mc, foot_mk[:, s, k]) for k in range(3)],
                                -1) for s in range(2)], 1)
    labelled, strides, ev_truth = _labelled_strides(events, r)
    meta = SessionMeta(subject=Subject(height_m=height, mass_kg=mass), sample_rate_hz=FPS,
                       devices=_devices(),
                       notes="gaitmap example data: real foot IMUs; subject height/mass "
                             f"{'given' if height_m else 'assumed'} {height} m / {mass} kg")
    truth = {
        "truth_foot_pos": foot60,
        "truth_contact": contact_from_events(ev_truth, fr.times),
        "truth_events": np.array(labelled, dtype=float).reshape(-1, 3),
        "truth_strides": np.array(strides, dtype=float).reshape(-1, 3),
        "truth_imu_foot_pos": np.stack(feet_pos, 1),
    }
    return Session(time=fr.times, imu_ori=imu_ori, imu_acc=imu_acc, insole_grf=grf,
                   insole_cop=cop, insole_contact=c60.astype(float), meta=meta, truth=truth)


def _transfer_grf(contact: np.ndarray, mass: float) -> np.ndarray:
    """Body weight on the feet in contact; through double support it passes linearly from the
    foot that was down first to the one that just landed."""
    T = contact.shape[0]
    grf = np.zeros((T, 2))
    w = mass * GRAVITY
    one = contact[:, 0] ^ contact[:, 1]
    grf[one] = w * contact[one]
    for a, e in contact_runs(contact[:, 0] & contact[:, 1]):
        n = e - a + 1
        ramp = (np.arange(n) + 0.5) / n
        lead = 0 if a > 0 and not contact[a - 1, 0] else 1  # the foot that just landed
        if a == 0:
            lead = 0 if e + 1 < T and not contact[e + 1, 1] else 1
        grf[a:e + 1, lead] = w * ramp
        grf[a:e + 1, 1 - lead] = w * (1 - ramp)
    return grf
