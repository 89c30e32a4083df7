"""Virtual sensors: the session arrays that two watches and two smart insoles would record.

From a `Motion` (SMPL tree, z up, 60 Hz) this computes, per DESIGN §2/§5/§6:

* `imu_ori` (T, 4, 4): the global rotation of each sensor's segment (skeleton.SENSOR_SEGMENTS:
  the forearm for a watch, the rear foot for an insole). Calibration is applied, so the rest
  pose reads identity.
* `imu_acc` (T, 4, 3): free acceleration (gravity removed, world frame) of each sensor point
  (skeleton.SENSOR_POINTS: the wrist joint for a watch, the ankle joint for an insole IMU, the
  same points the networks predict), by the ±4-frame second difference used by TransPose/PIP
  (`second_difference`).
* `insole_grf` (T, 2): vertical GRF per foot. The total is m (g + a_com,z) of the
  segment-mass CoM (anthropometry.body_com, same second difference), clipped at >= 0 and zero
  when no foot touches. Single support puts it all on one foot; double support shares it by
  the lever rule (where the CoM lies between the two feet's CoPs) weighted by a loading ramp
  that rises over `LOAD_RAMP_S` after touchdown and falls over the same time before liftoff.
* `insole_cop` (T, 2, 2): CoP per foot in the insole frame (skeleton.sole_points: origin under
  the ankle on the sole, x toward the toes, y lateral). Through each stance it travels from
  near the heel point to the toe tip (`stance_phase`), with a small lateral bulge, and stays
  on the part of the sole that touches (no load under a lifted heel or a raised forefoot;
  a backward step rolls toe → heel); zero while the foot is in the air.
* `insole_contact` (T, 2): `Motion.contact` when the source gives it, else `detect_contact`.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from services.body import rotations as rot
from services.body.anthropometry import body_com
from services.body.skeleton import (
    FOOT_HALF_WIDTH,
    FOOT_JOINTS,
    SENSOR_POINTS,
    SENSOR_SEGMENTS,
    TOE_JOINTS,
    Skeleton,
    sole_points,
)
from services.motion.clip import Motion
from services.motion.soles import sole_world
from services.sensors.format import INSOLE_NAMES, SENSOR_NAMES, Session, SessionMeta, Subject
from services.signals import GRAVITY, contact_runs, second_difference

if TYPE_CHECKING:
    from services.sensors.noise import NoiseModel

SENSOR_KEYS = ("time", "imu_ori", "imu_acc", "insole_grf", "insole_cop", "insole_contact")

# Contact detection (used only when the motion carries no contact labels): a foot is in contact
# when its lowest sole point is within CONTACT_HEIGHT_M of the floor (z = 0) and its slowest
# sole point moves slower than CONTACT_SPEED_MS; contact gaps and runs shorter than
# CONTACT_MIN_RUN_S are then removed.
CONTACT_HEIGHT_M = 0.03
CONTACT_SPEED_MS = 0.30
CONTACT_MIN_RUN_S = 0.05

# Stance model: weight is taken up over LOAD_RAMP_S after touchdown and released over
# LOAD_RAMP_S before liftoff (the ramp never drops below LOAD_FLOOR while the foot touches),
# and LEVER_FLOOR is added to each foot's lever share, so a touching foot always carries some
# load. A stance longer than NOMINAL_STANCE_S holds its CoP at midfoot between
# a loading roll of NOMINAL_STANCE_S / 2 and an unloading roll of the same length.
LOAD_RAMP_S = 0.10
LOAD_FLOOR = 0.05
LEVER_FLOOR = 0.05
NOMINAL_STANCE_S = 1.0
COP_START_FRAC = 0.10  # heel-strike CoP: this fraction of the heel→toe length past the heel
COP_ROLL_SHAPE = 0.6  # >0: the CoP rolls fast at heel-strike and push-off, slow at midstance
COP_LATERAL_FRAC = 0.3  # lateral bulge at midstance, fraction of the foot's half width
ROCKER_LIFT_M = 0.02  # heel this far above the ball (or the ball above the heel) carries no load


def _smoothstep(x: np.ndarray) -> np.ndarray:
    x = np.clip(x, 0.0, 1.0)
    return x * x * (3.0 - 2.0 * x)


def _clean_runs(contact: np.ndarray, min_len: int) -> np.ndarray:
    """Fill gaps shorter than min_len frames inside contact, then drop runs shorter than it."""
    c = np.asarray(contact, dtype=bool).copy()
    gaps = contact_runs(~c)
    for a, b in gaps:
        if a > 0 and b < len(c) - 1 and b - a + 1 < min_len:
            c[a : b + 1] = True
    for a, b in contact_runs(c):
        if b - a + 1 < min_len:
            c[a : b + 1] = False
    return c


def detect_contact(
    skel: Skeleton, joint_pos: np.ndarray, joint_quat: np.ndarray, fps: float
) -> np.ndarray:
    """Foot contact (T, 2) bool from sole height and speed (thresholds: CONTACT_* above)."""
    soles = sole_world(skel, joint_pos, joint_quat)  # (T, 2, 3, 3)
    speed = np.linalg.norm(np.gradient(soles, 1.0 / fps, axis=0), axis=-1)  # (T, 2, 3)
    low = soles[..., 2].min(axis=-1) <= CONTACT_HEIGHT_M
    slow = speed.min(axis=-1) <= CONTACT_SPEED_MS
    raw = low & slow
    min_len = max(1, round(CONTACT_MIN_RUN_S * fps))
    return np.stack([_clean_runs(raw[:, s], min_len) for s in range(2)], axis=1)


def stance_timing(contact: np.ndarray, fps: float) -> tuple[np.ndarray, np.ndarray]:
    """Seconds since touchdown and until liftoff (T, 2); inf where the run reaches the clip's
    start or end (the true touchdown or liftoff is unseen), nan while in the air."""
    T = contact.shape[0]
    since = np.full((T, 2), np.nan)
    until = np.full((T, 2), np.nan)
    for side in range(2):
        for a, b in contact_runs(contact[:, side]):
            idx = np.arange(a, b + 1)
            since[idx, side] = np.inf if a == 0 else (idx - a) / fps
            until[idx, side] = np.inf if b == T - 1 else (b - idx) / fps
    return since, until


def stance_phase(since: np.ndarray, until: np.ndarray) -> np.ndarray:
    """Roll-over phase in [0, 1]: 0 at touchdown, 1 at liftoff, 0.5 held through long stances.

    With h = min(stance, NOMINAL_STANCE_S) / 2, phase = ½·min(since/h, 1) + ½·(1 − min(until/h,
    1)); for stances up to NOMINAL_STANCE_S this is exactly since / stance.
    """
    with np.errstate(invalid="ignore"):
        length = since + until
        h = 0.5 * np.where(
            np.isfinite(length), np.minimum(length, NOMINAL_STANCE_S), NOMINAL_STANCE_S
        )
        h = np.maximum(h, 1e-9)
        phase = 0.5 * np.minimum(since / h, 1.0) + 0.5 * (1.0 - np.minimum(until / h, 1.0))
    return np.where(np.isnan(since), np.nan, phase)


def insole_axis(skel: Skeleton, side: int) -> tuple[np.ndarray, np.ndarray]:
    """Start (near the heel) and end (toe tip) of the CoP path, (x, y_lateral) in the insole
    frame."""
    pts = sole_points(skel, side)
    lateral = 1.0 if side == 0 else -1.0  # body +y is lateral for the left foot only
    heel = np.array([pts["heel"][0], lateral * pts["heel"][1]])
    toe_body = skel.offsets[TOE_JOINTS[side]] + pts["toe"]  # toe tip in the ankle frame, rest
    toe = np.array([toe_body[0], lateral * toe_body[1]])
    return heel + COP_START_FRAC * (toe - heel), toe


def insole_cop(
    skel: Skeleton, contact: np.ndarray, fps: float, soles: np.ndarray | None = None
) -> np.ndarray:
    """CoP per foot (T, 2, 2) in the insole frame; zero in the air.

    The roll along the heel→toe line follows the stance timing (`stance_phase`). Given the
    sole points' world positions `soles` (T, 2, 3, 3: heel, ball, toe), it also follows the
    foot's rockers: a stance that lands on the forefoot and leaves from the heel (a backward
    step) rolls toe → heel, and the CoP keeps to the part of the sole that touches (at least
    under the ball while the heel is ROCKER_LIFT_M above the ball, at the heel while the ball
    is that far above the heel; blended smoothly in between).
    """
    since, until = stance_timing(contact, fps)
    phase = stance_phase(since, until)
    cop = np.zeros((contact.shape[0], 2, 2))
    for side in range(2):
        ph = phase[:, side]
        on = ~np.isnan(ph)
        roll = ph + COP_ROLL_SHAPE * ph * (1.0 - ph) * (1.0 - 2.0 * ph)  # monotone in phase
        start, end = insole_axis(skel, side)
        if soles is not None:
            lead = soles[:, side, 0, 2] - soles[:, side, 1, 2]  # > 0: heel above the ball
            for a, b in contact_runs(contact[:, side]):
                if lead[a] - lead[b] > 0.5 * ROCKER_LIFT_M:
                    roll[a : b + 1] = 1.0 - roll[a : b + 1]
            ball_roll = (sole_points(skel, side)["ball"][0] - start[0]) / (end[0] - start[0])
            roll = np.minimum(roll, 1.0 - _smoothstep(-lead / ROCKER_LIFT_M))
            roll = np.maximum(roll, ball_roll * _smoothstep(lead / ROCKER_LIFT_M))
        xy = start + roll[on, None] * (end - start)
        xy[:, 1] += COP_LATERAL_FRAC * FOOT_HALF_WIDTH * skel.scale * np.sin(np.pi * ph[on])
        cop[on, side] = xy
    return cop


def cop_world(
    skel: Skeleton, joint_pos: np.ndarray, joint_quat: np.ndarray, cop: np.ndarray
) -> np.ndarray:
    """World positions (T, 2, 3) of the insole-frame CoPs (carried by the ankle bodies)."""
    out = np.empty((*cop.shape[:-1], 3))
    for side in range(2):
        lateral = 1.0 if side == 0 else -1.0
        ankle = FOOT_JOINTS[side]
        local = np.stack(
            [cop[:, side, 0], lateral * cop[:, side, 1], np.full(len(cop), -skel.ankle_height)],
            axis=-1,
        )
        out[:, side] = joint_pos[:, ankle] + rot.quat_apply(joint_quat[:, ankle], local)
    return out


def split_grf(
    total: np.ndarray, contact: np.ndarray, com: np.ndarray, cop_w: np.ndarray, fps: float
) -> np.ndarray:
    """Share the total vGRF (T,) between the feet (T, 2) by the lever rule × loading ramps."""
    d = cop_w[:, 0, :2] - cop_w[:, 1, :2]  # right → left
    dd = (d * d).sum(-1)
    lever = np.where(
        dd > 1e-12, ((com[:, :2] - cop_w[:, 1, :2]) * d).sum(-1) / np.maximum(dd, 1e-12), 0.5
    )
    lever = np.clip(lever, 0.0, 1.0)  # the left foot's share
    since, until = stance_timing(contact, fps)
    with np.errstate(invalid="ignore"):
        ramp = LOAD_FLOOR + (1 - LOAD_FLOOR) * _smoothstep(np.minimum(since, until) / LOAD_RAMP_S)
    ramp = np.where(contact, np.nan_to_num(ramp, nan=0.0), 0.0)
    w = ramp * (LEVER_FLOOR + np.stack([lever, 1.0 - lever], axis=-1))
    s = w.sum(-1, keepdims=True)
    share = np.divide(w, s, out=np.zeros_like(w), where=s > 0)
    return total[:, None] * share


def total_vgrf(com: np.ndarray, mass_kg: float, fps: float, contact: np.ndarray) -> np.ndarray:
    """m (g + a_com,z), clipped at >= 0, zero when neither foot touches (T,)."""
    a_z = second_difference(com[:, 2], fps)
    f = np.maximum(mass_kg * (GRAVITY + a_z), 0.0)
    return np.where(contact.any(axis=1), f, 0.0)


def clean_signals(motion: Motion) -> tuple[dict[str, np.ndarray], dict[str, np.ndarray]]:
    """Noise-free session arrays and the truth arrays (root_pos, joint_pos, joint_quat local,
    contact, grf) of one motion."""
    if motion.num_frames < 3:
        raise ValueError(f"motion has {motion.num_frames} frames; at least 3 are needed")
    if not motion.mass_kg > 0:
        raise ValueError(f"motion.mass_kg={motion.mass_kg} must be positive")
    fps = float(motion.fps)
    skel = motion.skeleton
    joint_pos, joint_quat = motion.global_pose()
    if motion.contact is not None:
        contact = np.asarray(motion.contact) > 0.5
    else:
        contact = detect_contact(skel, joint_pos, joint_quat, fps)

    imu_ori = rot.quat_normalize(joint_quat[:, list(SENSOR_SEGMENTS)])
    imu_acc = second_difference(joint_pos[:, list(SENSOR_POINTS)], fps)

    com = body_com(skel, motion.mass_kg, joint_pos, joint_quat)
    cop = insole_cop(skel, contact, fps, sole_world(skel, joint_pos, joint_quat))
    grf = split_grf(
        total_vgrf(com, motion.mass_kg, fps, contact),
        contact,
        com,
        cop_world(skel, joint_pos, joint_quat, cop),
        fps,
    )
    arrays = {
        "time": np.arange(motion.num_frames) / fps,
        "imu_ori": imu_ori,
        "imu_acc": imu_acc,
        "insole_grf": grf,
        "insole_cop": cop,
        "insole_contact": contact.astype(np.float64),
    }
    truth = {
        "root_pos": np.asarray(motion.root_pos, dtype=float).copy(),
        "joint_pos": joint_pos,
        "joint_quat": np.asarray(motion.local_quat, dtype=float).copy(),
        "contact": contact.astype(np.float64),
        "grf": grf.copy(),
    }
    return arrays, truth


def virtual_sensors(
    motion: Motion, *, noise: NoiseModel | None, rng: np.random.Generator
) -> dict[str, np.ndarray]:
    """The session arrays (SENSOR_KEYS) of a motion, with `noise` applied unless None."""
    arrays, _ = clean_signals(motion)
    return arrays if noise is None else noise.apply(arrays, rng)


def foot_length(skel: Skeleton) -> float:
    """Heel-to-toe-tip length of the sole (m), the CoP's full range."""
    _, end = insole_axis(skel, 0)
    heel_x = sole_points(skel, 0)["heel"][0]
    return float(end[0] - heel_x)


def motion_to_session(
    motion: Motion, noise: NoiseModel | None, rng: np.random.Generator, *, notes: str = ""
) -> Session:
    """A session v1 of the motion's virtual sensors, carrying the truth arrays.

    truth_root_pos (T, 3), truth_joint_pos (T, 24, 3) global, truth_joint_quat (T, 24, 4)
    local w,x,y,z, truth_contact (T, 2), truth_grf (T, 2) the clean vGRF in N.
    """
    clean, truth = clean_signals(motion)
    arrays = clean if noise is None else noise.apply(clean, rng)
    kind = "noisy" if noise is not None else "noise-free"
    devices = {name: {"model": f"virtual IMU ({kind})"} for name in SENSOR_NAMES}
    devices |= {name: {"model": f"virtual insole ({kind})"} for name in INSOLE_NAMES}
    meta = SessionMeta(
        subject=Subject(
            height_m=motion.height_m,
            mass_kg=motion.mass_kg,
            foot_length_m=foot_length(motion.skeleton),
        ),
        sample_rate_hz=float(motion.fps),
        devices=devices,
        notes=notes,
    )
    return Session(
        **{k: arrays[k] for k in SENSOR_KEYS},
        meta=meta,
        truth={f"truth_{k}": v for k, v in truth.items()},
    )
