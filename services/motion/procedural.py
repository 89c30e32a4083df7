"""Procedural gait: programmes of clinical activities synthesised as SMPL motion with contacts.

Pipeline: footstep plan (footsteps.py) → per-foot trajectories with heel / toe rockers
(foot_motion.py) → pelvis path between the feet, kept within the legs' reach and low enough at
each toe-off for the trailing knee to stay bent (pelvis.py) → push-off: the heel raised as far
as that knee needs, feet and pelvis redone (twice) → swing lift sized for the target knee
flexion, toe clearance → analytic leg IK on the SMPL offsets (leg_ik.py) → spine, head and
arms (upper_body.py) → the pelvis shifted so the whole-body CoM follows an inverted pendulum whose
ZMP stays within the support (com_dynamics.py; three
passes). Everything is vectorised over frames; Python loops run per step only.

`generate(programme, subject, fps)` synthesises a given programme; `generate_motion(seed,
seconds, fps)` draws a subject and a random programme from the seed (deterministic in it).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import replace

import numpy as np

from services.body import rotations as rot
from services.body.anthropometry import body_com
from services.body.skeleton import NUM_JOINTS, Skeleton
from services.motion.activities import (
    Activity,
    Stand,
    draw_subject,
    random_programme,
)
from services.motion.clip import Motion
from services.motion.com_dynamics import feasible_cop, lipm_com
from services.motion.foot_motion import (
    FootGeometry,
    FootTrack,
    StanceTable,
    add_lift,
    base_track,
    foot_geometry,
    lift_probe,
    push_off_anchors,
    push_off_pitch,
)
from services.motion.footsteps import SIDE_SIGN, Plan, plan_programme
from services.motion.gait_params import GaitParams, Pathology, Subject
from services.motion.leg_ik import ANKLE, HIP, KNEE, TOE, LegGeometry, leg_geometry, solve_leg
from services.motion.pelvis import PelvisTrack, pelvis_track
from services.motion.signals import frame_times
from services.motion.upper_body import upper_body

__all__ = [
    "Activity",
    "GaitParams",
    "Pathology",
    "Plan",
    "Subject",
    "generate",
    "generate_motion",
    "synthesize",
]

KNEE_AXIS_FOOT_SHARE = 0.5  # the knee points between the foot and the path heading
MAX_LIFT_FRAC = 0.45  # of the leg length
COM_PASSES = 3  # pelvis corrections towards the inverted-pendulum CoM path
PUSH_OFF_PASSES = 2  # push-off → feet → pelvis refinements (the pelvis rises as legs shorten)


def synthesize(plan: Plan, fps: float = 60.0, frames: int | None = None) -> Motion:
    """The Motion of a plan at fps; `frames` (default: the whole plan) trims the end."""
    if not 1.0 <= fps <= 1000.0:
        raise ValueError(f"fps={fps} outside 1–1000")
    n = int(math.floor(plan.end_time * fps)) + 1 if frames is None else int(frames)
    if n < 2:
        raise ValueError(f"{n} frames requested; need at least 2")
    total = int(math.floor(plan.end_time * fps)) + 1
    t = frame_times(max(n, total), fps)
    subject = plan.subject
    skel = Skeleton(subject.height_m)
    feet_geo = (foot_geometry(skel, 0), foot_geometry(skel, 1))
    legs = (leg_geometry(skel, 0), leg_geometry(skel, 1))
    offset = np.zeros((t.shape[0], 2))
    for k in range(COM_PASSES + 1):
        local, pelvis, tracks, tables = _pose(plan, t, fps, skel, feet_geo, legs, offset)
        if k == COM_PASSES:
            break
        # shift the pelvis by the gap between the pose's CoM and the pendulum's
        pos, glob = skel.fk(local, pelvis.pos)
        com = body_com(skel, subject.mass_kg, pos, glob)
        cop, support = feasible_cop(com, tracks, feet_geo, fps)
        offset = offset + lipm_com(cop, support, com, fps) - com[:, :2]
    contact = np.stack([tracks[0].contact, tracks[1].contact], axis=-1).astype(float)
    return Motion(
        fps=float(fps),
        root_pos=pelvis.pos[:n].copy(),
        local_quat=local[:n].copy(),
        height_m=subject.height_m,
        mass_kg=subject.mass_kg,
        contact=contact[:n].copy(),
        labels=list(plan.labels),
    )



def _pose(plan: Plan, t: np.ndarray, fps: float, skel: Skeleton,
          feet_geo: tuple[FootGeometry, FootGeometry], legs: tuple[LegGeometry, LegGeometry],
          xy_offset: np.ndarray) -> tuple[np.ndarray, PelvisTrack, tuple[FootTrack, FootTrack],
                                          tuple[StanceTable, StanceTable]]:
    """Local rotations (N, 24, 4), pelvis, foot tracks and stance tables of a plan whose
    pelvis path is shifted by xy_offset (N, 2)."""
    tables = plan.stances
    anchors = (push_off_anchors(feet_geo[0], tables[0]), push_off_anchors(feet_geo[1], tables[1]))
    tracks = tuple(base_track(feet_geo[s], tables[s], t, SIDE_SIGN[s]) for s in (0, 1))
    pelvis = pelvis_track(plan, t, fps, tracks, legs, anchors, xy_offset)
    # push-off: raise the heel at toe-off as far as the trailing knee needs, then redo the feet
    # and the pelvis (whose reach bound only loosens when an ankle comes closer)
    for _ in range(PUSH_OFF_PASSES):
        tables = tuple(_with_push_off(tables[s], feet_geo[s], legs[s], pelvis, t) for s in (0, 1))
        tracks = tuple(base_track(feet_geo[s], tables[s], t, SIDE_SIGN[s]) for s in (0, 1))
        pelvis = pelvis_track(plan, t, fps, tracks, legs, anchors, xy_offset)
    local = np.zeros((t.shape[0], NUM_JOINTS, 4))
    local[..., 0] = 1.0
    local[:, 0] = pelvis.quat
    for side in (0, 1):
        track, leg = tracks[side], legs[side]
        add_lift(track, feet_geo[side], _knee_lift(track, leg, _hip_path(leg, pelvis), t))
        mix = track.yaw + (1.0 - KNEE_AXIS_FOOT_SHARE) * np.angle(
            np.exp(1j * (pelvis.heading - track.yaw))
        )
        axis = np.stack([-np.sin(mix), np.cos(mix), np.zeros_like(mix)], axis=-1)
        hip_l, knee_l, ankle_l, _ = solve_leg(
            leg, pelvis.pos, pelvis.quat, track.pos, track.quat(), axis
        )
        local[:, HIP[side]] = hip_l
        local[:, KNEE[side]] = knee_l
        local[:, ANKLE[side]] = ankle_l
        local[:, TOE[side]] = track.toe_quat()
    upper_body(local, pelvis.quat, pelvis.heading, pelvis.channels)
    return local, pelvis, tracks, tables

def _hip_path(leg: LegGeometry, pelvis: PelvisTrack) -> np.ndarray:
    """World position (N, 3) of one leg's hip joint."""
    return pelvis.pos + rot.quat_apply(pelvis.quat, np.broadcast_to(leg.hip, pelvis.pos.shape))


def _knee_lift(track: FootTrack, leg: LegGeometry, hip: np.ndarray, t: np.ndarray) -> np.ndarray:
    """Lift (J,) of each swing's ankle at the lift bump's peak that bends the knee to the
    swing's knee_peak there (hip: the hip joint's path at times t)."""
    t_pk, ankle_pk = lift_probe(track, t)
    if not t_pk.size:
        return np.zeros(0)
    hip_pk = np.stack([np.interp(t_pk, t, hip[:, d]) for d in range(3)], axis=-1)
    want = leg.length(track.knee_peak)
    dh2 = ((hip_pk[:, :2] - ankle_pk[:, :2]) ** 2).sum(-1)
    z_req = hip_pk[:, 2] - np.sqrt(np.maximum(want**2 - dh2, (0.35 * want) ** 2))
    return np.clip(z_req - ankle_pk[:, 2], 0.0, MAX_LIFT_FRAC * leg.max_length)


def _with_push_off(
    tab: StanceTable, geo: FootGeometry, leg: LegGeometry, pelvis: PelvisTrack, t: np.ndarray
) -> StanceTable:
    """tab with toe-off pitches raised so each trailing knee is bent by knee_off at lift-off."""
    hip = _hip_path(leg, pelvis)
    t_off = np.clip(tab.t_off, t[0], t[-1])
    hip_off = np.stack([np.interp(t_off, t, hip[:, d]) for d in range(3)], axis=-1)
    pitch = push_off_pitch(geo, tab, hip_off, leg.length(tab.knee_off))
    return replace(tab, pitch_off=pitch)


def generate(
    programme: Sequence[Activity],
    subject: Subject,
    fps: float = 60.0,
    heading: float = 0.0,
    start: tuple[float, float] = (0.0, 0.0),
) -> Motion:
    """Synthesise a programme of activities for a subject, starting at `start` (m) facing
    `heading` (rad from +x, counter-clockwise)."""
    return synthesize(plan_programme(programme, subject, heading, start), fps)


def generate_motion(seed: int, seconds: float, fps: float = 60.0) -> Motion:
    """A random subject doing a random programme, exactly round(seconds · fps) frames long.

    Deterministic in seed. The subject is 1.45–2.0 m tall, 40–130 kg with a BMI of 16–40; the
    programme mixes standing (and weight shifting), walks at 0.3–2.0 m/s with gait initiation,
    termination and turns, turns on the spot, side and backward steps, and, in about 30 % of
    programmes, one pathological gait pattern."""
    if not 0.1 <= seconds <= 7200.0:
        raise ValueError(f"seconds={seconds} outside 0.1–7200 s")
    rng = np.random.default_rng(seed)
    subject = draw_subject(rng)
    programme = random_programme(rng, subject, seconds)
    heading = float(rng.uniform(-math.pi, math.pi))
    start = (float(rng.uniform(-2.0, 2.0)), float(rng.uniform(-2.0, 2.0)))
    plan = plan_programme(programme, subject, heading, start)
    if plan.end_time < seconds:
        programme.append(Stand(duration=seconds - plan.end_time + 1.0))
        plan = plan_programme(programme, subject, heading, start)
    motion = synthesize(plan, fps, frames=int(round(seconds * fps)))
    motion.labels = _labels_in(plan, seconds)
    return motion


def _labels_in(plan: Plan, seconds: float) -> list[str]:
    """Labels of the activities that start within the first `seconds` (a walk's
    gait_termination only if the walk also ends within them), in order of appearance."""
    out: list[str] = []
    for seg in plan.segments:
        if seg.t0 >= seconds:
            break
        for lab in seg.labels:
            if lab == "gait_termination" and seg.t1 > seconds:
                continue
            if lab not in out:
                out.append(lab)
    return out
