"""A gait-lab recording made from a known procedural walk: the control row of `grip eval lab`.

Plug-in Gait markers are placed on the motion's SMPL segments so that the lab import's own
joint-centre models (Harrington hips, chord knees and ankles, heel→toe feet) land on the SMPL
joints; one force plate carries one stance of the left foot; the events are the motion's
contact edges. Written as a C3D (ezc3d), it goes through exactly the path a real recording
takes, so its scores separate what the import loses from what the networks miss on real data.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from services import lab
from services.body import rotations as rot
from services.formats import c3d
from services.formats.c3d import C3dAnalogs
from services.motion.activities import Activity, Stand, Walk
from services.motion.clip import Motion
from services.motion.gait_params import GaitParams, Subject
from services.motion.procedural import generate
from services.sensors import synth
from services.signals import contact_runs

RATE, ANALOG_RATE = 100.0, 200.0
KNEE_WIDTH_M, ANKLE_WIDTH_M = 0.10, 0.07
CONTROL_SUBJECT = Subject(1.72, 68.0)
CONTROL_PROGRAMME: tuple[Activity, ...] = (
    Stand(0.6), Walk(14, GaitParams(speed=1.15, cadence=108.0)), Stand(0.6))
PLATE_HALF_SIZE_M = (0.3, 0.2)


@dataclass
class ControlTrial:
    """A procedural walk at RATE with its markers (m, our world), one plate and events."""

    motion: Motion
    markers: dict[str, np.ndarray]
    plate_force: np.ndarray  # (N, 3) at ANALOG_RATE
    plate_cop: np.ndarray  # (N, 3)
    plate_centre: np.ndarray  # (3,)
    stance: tuple[int, int]  # motion frames of the stance on the plate
    events: list[tuple[float, str, str]] = field(default_factory=list)  # (t, context, label)


def virtual_markers(motion: Motion, knee_width: float = KNEE_WIDTH_M,
                    ankle_width: float = ANKLE_WIDTH_M) -> dict[str, np.ndarray]:
    """Plug-in Gait markers (T, 3) on a motion's segments (see the module doc)."""
    skel = motion.skeleton
    pos, glob = motion.global_pose()
    s = skel.scale
    r = lab.MARKER_RADIUS_M

    def at(j: int, local: np.ndarray) -> np.ndarray:
        return pos[:, j] + rot.quat_apply(glob[:, j], np.broadcast_to(local, pos[:, j].shape))

    def axis(j: int, v: np.ndarray) -> np.ndarray:
        return rot.quat_apply(glob[:, j], np.broadcast_to(np.asarray(v, float), pos[:, j].shape))

    half_hips = 0.5 * abs(skel.offsets[1, 1] - skel.offsets[2, 1])
    pw, pd = (half_hips - 0.0073) / 0.33, 0.16  # Harrington's regression, inverted
    hip_mid = 0.5 * (pos[:, 1] + pos[:, 2])
    asis = hip_mid - axis(0, np.array([-0.24 * pd - 0.0099, 0.0, -0.30 * pw - 0.0109]))
    m = {"LASI": asis + axis(0, np.array([0, pw / 2, 0])),
         "RASI": asis - axis(0, np.array([0, pw / 2, 0])),
         "SACR": asis - axis(0, np.array([pd, 0, 0]))}
    for k, (side, p, hip, knee, ankle, elbow, wrist, shoulder) in enumerate(
            (("L", 1.0, 1, 4, 7, 18, 20, 16), ("R", -1.0, 2, 5, 8, 19, 21, 17))):
        knee_ax = axis(hip, lab.REST["thigh"][k][:, 1])  # the knee axis, pointing left
        m[f"{side}KNE"] = pos[:, knee] + p * (knee_width / 2 + r) * knee_ax
        m[f"{side}THI"] = 0.5 * (pos[:, hip] + pos[:, knee]) + p * 0.07 * knee_ax
        shank_ax = axis(knee, lab.REST["shank"][k][:, 1])
        m[f"{side}ANK"] = pos[:, ankle] + p * (ankle_width / 2 + r) * shank_ax
        m[f"{side}TIB"] = 0.5 * (pos[:, knee] + pos[:, ankle]) + p * 0.07 * shank_ax
        heel = at(ankle, np.array([-0.06, 0.0, -0.04]) * s)
        m[f"{side}HEE"] = heel
        m[f"{side}TOE"] = heel + axis(ankle, lab.REST["foot"][k][:, 0] * 0.2 * s)
        radial = axis(elbow, lab.REST["forearm"][k][:, 0])
        m[f"{side}WRA"] = pos[:, wrist] + 0.03 * radial
        m[f"{side}WRB"] = pos[:, wrist] - 0.03 * radial
        m[f"{side}ELB"] = pos[:, elbow]
        m[f"{side}SHO"] = pos[:, shoulder]  # raised onto the shoulder below
    m["C7"] = at(9, np.array([-0.08, 0, 0.20]) * s)
    m["T10"] = at(9, np.array([-0.09, 0, 0.0]) * s)
    m["CLAV"] = at(9, np.array([0.07, 0, 0.18]) * s)
    m["STRN"] = at(9, np.array([0.09, 0, 0.02]) * s)
    up = lab.unit(0.5 * (m["C7"] + m["CLAV"]) - 0.5 * (m["T10"] + m["STRN"]))
    for side in ("L", "R"):
        m[f"{side}SHO"] = m[f"{side}SHO"] + (lab.SHOULDER_OFFSET_M + r) * up
    return m


def control_trial(programme: tuple[Activity, ...] = CONTROL_PROGRAMME,
                  subject: Subject = CONTROL_SUBJECT, heading: float = 0.5,
                  start: tuple[float, float] = (0.3, -0.2), plate_stance: int = 2
                  ) -> ControlTrial:
    """The control walk at RATE, its markers, a plate under its `plate_stance`-th left stance
    (force and CoP from the virtual insole, synth.clean_signals) and its events."""
    motion = generate(list(programme), subject, RATE, heading=heading, start=start)
    arrays, _ = synth.clean_signals(motion)
    a, e = contact_runs(motion.contact[:, 0] > 0.5)[plate_stance]
    pos, glob = motion.global_pose()
    cop_w = synth.cop_world(motion.skeleton, pos, glob, arrays["insole_cop"])[:, 0]
    n = int(round(motion.num_frames * ANALOG_RATE / RATE))  # C3D: whole analog frames
    t_an, t_pt = np.arange(n) / ANALOG_RATE, np.arange(motion.num_frames) / RATE
    on = np.zeros(motion.num_frames)
    on[a:e + 1] = 1.0
    force = np.zeros((n, 3))
    force[:, 2] = np.interp(t_an, t_pt, arrays["insole_grf"][:, 0] * on)
    cop = np.stack([np.interp(t_an, t_pt, cop_w[:, k]) for k in range(3)], 1)
    cop[:, 2] = 0.0
    centre = np.array([cop_w[(a + e) // 2, 0], cop_w[(a + e) // 2, 1], 0.0])
    events = []
    for s, side in enumerate(("Left", "Right")):
        for ra, rb in contact_runs(motion.contact[:, s] > 0.5):
            if ra > 0:
                events.append(((ra - 0.5) / RATE, side, "Foot Strike"))
            if rb < motion.num_frames - 1:
                events.append(((rb + 0.5) / RATE, side, "Foot Off"))
    return ControlTrial(motion, virtual_markers(motion), force, cop, centre, (a, e), events)


def control_angles(trial: ControlTrial, frames: int, fps: float = 60.0) -> np.ndarray:
    """The walk's own clinical angles (frames, 2, 4, 3) at fps — pelvis, hip, knee, ankle per
    side, degrees — in the layout of the imports' truth_lab_angles: what a perfect lab model
    would report."""
    from services.analysis import clinical_angles as ca
    from services.analysis.exports import progression_heading
    from services.motion.resample import resample

    m = trial.motion
    root, local = resample(m.root_pos, m.local_quat, m.fps, fps)
    n = min(frames, root.shape[0])
    joints = ca.joint_angles(local[:n])
    pelvis = ca.pelvis_angles(local[:n, 0], progression_heading(root[:n], local[:n, 0], fps))
    out = np.full((frames, 2, 4, 3), np.nan)
    for s, side in enumerate(ca.SIDES):
        out[:n, s, 0] = pelvis[side]
        for j, joint in enumerate(ca.JOINTS):
            out[:n, s, j + 1] = joints[joint][side]
    return out


def write_c3d(trial: ControlTrial, path: str | Path, *, units: str = "mm", up: str = "z",
              y_screen: bool = True, with_plate: bool = True) -> Path:
    """The trial as a C3D in `units` (mm or m) with vertical axis `up` (POINT:Y_SCREEN says
    so unless y_screen is False): markers, subject (PROCESSING), one type-2 force plate whose
    own axes are our world's, and the events."""
    if units not in ("mm", "m"):
        raise ValueError(f"units={units!r} must be 'mm' or 'm'")
    scale = 1000.0 if units == "mm" else 1.0
    M = lab.up_rotation(up).T  # ours → file
    points = {k: v @ M.T * scale for k, v in trial.markers.items()}
    processing = {"Bodymass": [trial.motion.mass_kg], "Height": [trial.motion.height_m * 1000.0]}
    for side in ("L", "R"):
        processing[f"{side}KneeWidth"] = [KNEE_WIDTH_M * 1000.0]
        processing[f"{side}AnkleWidth"] = [ANKLE_WIDTH_M * 1000.0]
    analogs = None
    if with_plate:
        f = trial.plate_force
        p = (trial.plate_cop - trial.plate_centre) * scale
        moments = np.stack([p[:, 1] * f[:, 2], -p[:, 0] * f[:, 2],
                            p[:, 0] * f[:, 1] - p[:, 1] * f[:, 0]], 1)
        hx, hy = PLATE_HALF_SIZE_M
        half = np.array([[hx, hy, 0], [-hx, hy, 0], [-hx, -hy, 0], [hx, -hy, 0]])
        mu = "Nmm" if units == "mm" else "Nm"
        analogs = C3dAnalogs(rate=ANALOG_RATE, labels=["Fx1", "Fy1", "Fz1", "Mx1", "My1", "Mz1"],
                             values=np.concatenate([f, moments], 1).T,
                             units=["N", "N", "N", mu, mu, mu],
                             plate_corners=[(trial.plate_centre + half) @ M.T * scale])
    return c3d.write_c3d(path, RATE, points, units=units,
                         point_params={"Y_SCREEN": [f"+{up.upper()}"]} if y_screen else None,
                         analogs=analogs,
                         events=[c3d.C3dEvent(t, side, label) for t, side, label in trial.events],
                         params={"PROCESSING": processing})
