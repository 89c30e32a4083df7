"""gaitmap's example data as a session: its real foot IMUs (instep, 204.8 Hz) calibrated as
raw device recordings are (devices.calibrate: VQF orientation, tilt from the first still
standing, heading from the stride directions of the first walking stretch), and
zero-velocity-updated foot paths; insoles modelled from the foot gyro events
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
from services.lab.geometry import ELBOW, EZ, WRIST
from services.lab.recording import IC, TO, LabImportError
from services.lab.segments import TRUNK_LEAN_RAD
from services.lab.session import FPS, _Frames
from services.motion.upper_body import upper_body
from services.sensors.devices import align as al
from services.sensors.devices.calibrate import (
    foot_heading,
    gravity_axis_deg,
    mean_quat,
    segment_orientation,
    still_and_walk,
    vqf_orientation,
)
from services.sensors.devices.quality import warnings as quality_warnings
from services.sensors.devices.raw import DeviceImportError
from services.sensors.format import Session, SessionMeta, Subject
from services.sensors.odometry import foot_odometry, positions, zupt_velocity
from services.sensors.synth import insole_cop
from services.signals import GRAVITY, contact_runs, lowpass, second_difference

GAITMAP_IMU_RATE = 204.8
GAITMAP_MOCAP_RATE = 100.0
GAITMAP_SUBJECT = (1.75, 75.0)  # the example data carries no subject; documented defaults
STILL_MIN_S = 0.5  # the recording stands about 0.9 s before walking (the raw path asks 1 s)
STILL_GYRO_DPS = 20.0  # a foot whose gyro reads below this (deg/s) for STILL_S is standing
SWING_PEAK_DPS = 150.0  # swing: the toes-up rotation about the foot's y axis exceeds this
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


def _foot_tracks(acc: np.ndarray, gyr: np.ndarray, r: float, fr: _Frames
                 ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """One foot IMU in its VQF earth frame (the raw-device path's filter,
    devices.calibrate.vqf_orientation): orientation and band-limited free acceleration on the
    60 Hz grid (as devices.calibrate), and the zero-velocity-updated path at the IMU rate r
    (gyro stills, `_stills`; services.sensors.odometry.zupt_velocity)."""
    q = vqf_orientation(np.radians(gyr), acc, 1.0 / r)
    free = rot.quat_apply(q, acc) - GRAVITY * EZ
    vel, _ = zupt_velocity(free, _stills(gyr, r), r)
    t = np.arange(len(acc)) / r
    return rot.quat_normalize(fr.slerp(q)), al.band(t, free, fr.times), positions(vel, r)


def _calibrated_feet(source: str, acc: np.ndarray, gyr: np.ndarray, r: float, fr: _Frames,
                     contact: np.ndarray) -> tuple[list[np.ndarray], list[np.ndarray],
                                                   list[np.ndarray], dict[str, Any], slice]:
    """Both foot IMUs calibrated as a raw recording's (devices.calibrate): the first still
    standing and the walking stretch after it (`still_and_walk`), each foot's heading α from
    the directions of its strides there (`foot_heading`: foot odometry between the contacts),
    the segment orientation Rz(−α)·D(t)·Rz(α)·STANDING (`segment_orientation`); the free
    acceleration and the ZUPT path turned by Rz(−α) (the walking direction is +x). Returns
    the segment orientations, free accelerations (60 Hz), paths (IMU rate), the calibration
    quality by foot and the walking stretch (60 Hz frames)."""
    tracks = [_foot_tracks(acc[:, s], gyr[:, s], r, fr) for s in range(2)]
    feet = [f"{side}_foot" for side in SIDES]
    acc60 = {f: fr.linear(acc[:, s]) for s, f in enumerate(feet)}
    try:
        (sa, se), walk = still_and_walk(
            source, acc60, {f: fr.linear(np.radians(gyr[:, s])) for s, f in enumerate(feet)},
            STILL_MIN_S)
    except DeviceImportError as e:
        raise LabImportError(str(e)) from None
    seg_q, free, paths, quality = [], [], [], {}
    for s, foot in enumerate(feet):
        q, fa, pos = tracks[s]
        odo = foot_odometry(fa, q, contact[:, s], FPS)
        try:
            alpha, spread, n = foot_heading(odo, walk)
        except DeviceImportError as e:
            raise LabImportError(f"{source}: {foot}: cannot find its heading ({e})") from None
        q_stand = mean_quat(q[sa:se])
        tilt = gravity_axis_deg(-acc60[foot][sa:se].mean(0), q_stand)
        turn = rot.quat_about_z(np.array(-alpha))
        seg_q.append(segment_orientation(q, q_stand, alpha, foot))
        free.append(rot.quat_apply(turn, fa))
        paths.append(rot.quat_apply(turn, pos))
        quality[foot] = {"gravity_axis_deg": round(tilt, 3),
                         "heading_spread_deg": round(spread, 3),
                         "heading_deg": round(math.degrees(alpha), 2), "heading_strides": n}
        if found := quality_warnings(quality[foot]):  # past quality.LIMITS, as a raw recording
            quality[foot]["warnings"] = found
    return seg_q, free, paths, quality, walk


def _lab_to_walking(foot_mk: np.ndarray, walk: slice) -> np.ndarray:
    """The foot markers' centres (T, 2, 3, lab frame) turned into the calibration's frame
    (the walking direction +x): the lab's axes are all the calibration cannot know, so their
    angle to the walking direction is the markers' (both feet's mean displacement over the
    walking stretch)."""
    mid = np.nanmean(foot_mk, axis=1)
    ok = np.flatnonzero(np.isfinite(mid[walk]).all(-1)) + walk.start
    if len(ok) < 2:
        raise LabImportError("no foot markers over the first walking stretch")
    d = mid[ok[-1], :2] - mid[ok[0], :2]
    return rot.quat_apply(rot.quat_about_z(np.array(-math.atan2(d[1], d[0]))), foot_mk)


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


def _devices(quality: dict[str, dict[str, Any]]) -> dict[str, dict[str, Any]]:
    """The session's devices: the real foot IMUs with their calibration quality, the
    synthetic wrists and insoles."""
    devices: dict[str, dict[str, Any]] = {
        f"{side}_foot": {"model": "gaitmap real foot IMU (instep, 204.8 Hz), calibrated as a "
                                  "raw recording's (still standing, stride direction)",
                         "synthetic": False, "calibration": quality[f"{side}_foot"]}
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

    Calibration: the raw-device path's (devices.calibrate, `_calibrated_feet`): VQF
    orientation, the first still standing gives the tilt, each foot's stride directions over
    the first walking stretch its heading (foot odometry between the insole contacts), the
    walking direction is +x; free acceleration rotated to that frame, gravity removed. The
    markers are truth only; their one use in the calibration's frame is the lab's axes
    (`_lab_to_walking`: truth_foot_pos turned so that the walking stretch runs along +x).
    Insoles: contact between the gyro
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
    ev = {side: gyro_events(gyr[:, s], r) for s, side in enumerate(SIDES)}
    contact = contact_from_events(ev, times) > 0.5
    # 60 Hz grid
    n = int(math.floor((T - 1) / r * FPS + 1e-6)) + 1
    fr = _Frames(times=np.arange(n) / FPS, src=np.arange(n) / FPS * r)
    c60 = fr.nearest(contact)
    feet_q, feet_acc, zupt, quality, walk = _calibrated_feet(str(folder), acc, gyr, r, fr, c60)
    feet_pos = [fr.linear(p) for p in zupt]
    imu_ori, imu_acc = _with_wrists(skel, feet_pos, feet_q, feet_acc, n)
    grf = _transfer_grf(c60, mass)
    cop = insole_cop(skel, c60, FPS)
    # truth
    foot_mk = np.stack([np.mean([markers[f"{p}_{m}"] for m in ("TOE", "FCC", "FM5")], axis=0)
                        for p in ("L", "R")], 1)
    foot60 = np.stack([np.stack([np.interp(fr.times, t_mc, foot_mk[:, s, k]) for k in range(3)],
                                -1) for s in range(2)], 1)
    foot60 = _lab_to_walking(foot60, walk)
    labelled, strides, ev_truth = _labelled_strides(events, r)
    meta = SessionMeta(subject=Subject(height_m=height, mass_kg=mass), sample_rate_hz=FPS,
                       devices=_devices(quality),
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
