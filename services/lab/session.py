"""A lab recording as a session v1 with virtual wearables and the lab's measurements as truth,
resampled to 60 Hz (FPS). Foot IMUs: the foot frame; free acceleration of the ankle centre by
double differentiation (signals.second_difference, the training data's ±4-frame stride). Wrist
IMUs: the forearm frame and the wrist centre (midpoint of the wrist markers) when the file has
arm markers, calibrated onto the model's arm; without them SYNTHESISED from the upper-body
model (see segments), and the devices metadata marks them synthetic. Insoles: where a force
plate carries one foot (see contact), that plate's vertical force, its CoP in the insole frame
and contact from the force; elsewhere (steps off the plates) a model: contact from the markers,
vertical force m·(g + a_z) of the lab's centre of mass (or of the pelvis) shared between the
feet by synth.split_grf, CoP rolling heel→toe (synth.insole_cop). truth_* arrays (60 Hz unless
noted): truth_root_pos (T, 3) the SMPL pelvis joint; truth_joint_pos (T, 24, 3) the marker
joint centres (pelvis, hips, knees, ankles; shoulders, elbows, wrists with arm markers), NaN
for joints markers do not give; truth_joint_quat (T, 24, 4) local rotations of the marker
segments (model parts for the rest); truth_contact (T, 2) from the lab's events (else the
plates / markers); truth_grf (T, 2) plate vGRF, NaN where no plate measures the foot;
truth_events (E, 3) [time s, side 0/1, 0 IC / 1 TO]; truth_lab_angles (T, 2, 4, 3)
pelvis/hip/knee/ankle degrees and truth_lab_moments (T, 2, 3, 3) hip/knee/ankle N·m/kg from
the lab model when the file has them (NaN otherwise); truth_belt_velocity (3,) m/s (zero over
ground).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from services.analysis.events import SIDES, SideEvents, contact_from_events
from services.analysis.exports import progression_heading
from services.body import rotations as rot
from services.body.skeleton import NUM_JOINTS, Skeleton
from services.lab.contact import (
    CONTACT_N,
    _belt_velocity,
    _feet_on_plates,
    _merge_contact,
    _plates_at,
    still_feet,
    zeni_events,
)
from services.lab.geometry import ANKLE, ELBOW, HIP, KNEE, SHOULDER, WRIST
from services.lab.marker_set import (
    LEG_ROLES,
    PELVIS_ROLES,
    MarkerSet,
    choose_marker_set,
    missing_markers_message,
)
from services.lab.readers import read_c3d, read_opensim
from services.lab.recording import IC, TO, LabImportError, LabRecording
from services.lab.segments import (
    ARM_SWING_GAIN,
    _arm_centres,
    _assemble,
    _Body,
    _global_rotations,
    _legs,
    _roles,
    _valid_span,
    flat_foot,
)
from services.sensors.format import Session, SessionMeta, Subject, write_session
from services.sensors.synth import insole_cop, split_grf
from services.signals import GRAVITY, contact_runs, second_difference

FPS = 60.0


@dataclass
class _Frames:
    """What is sampled on the 60 Hz grid."""

    times: np.ndarray
    src: np.ndarray  # fractional source frame of each 60 Hz sample

    def linear(self, x: np.ndarray) -> np.ndarray:
        i0 = np.clip(np.floor(self.src).astype(int), 0, x.shape[0] - 2)
        w = (self.src - i0).reshape(-1, *([1] * (x.ndim - 1)))
        return x[i0] * (1 - w) + x[i0 + 1] * w

    def slerp(self, q: np.ndarray) -> np.ndarray:
        i0 = np.clip(np.floor(self.src).astype(int), 0, q.shape[0] - 2)
        w = self.src - i0
        return rot.quat_slerp(q[i0], q[i0 + 1], w.reshape(-1, *([1] * (q.ndim - 2))))

    def nearest(self, x: np.ndarray) -> np.ndarray:
        return x[np.clip(np.round(self.src).astype(int), 0, x.shape[0] - 1)]


def _lab_outputs(rec: LabRecording, ms: MarkerSet, span: slice, fr: _Frames
                 ) -> tuple[np.ndarray, np.ndarray]:
    T = len(fr.times)
    angles = np.full((T, 2, 4, 3), np.nan)
    moments = np.full((T, 2, 3, 3), np.nan)
    for s, side in enumerate(SIDES):
        for j, joint in enumerate(("pelvis", "hip", "knee", "ankle")):
            label = ms.angles.get(f"{side}_{joint}")
            if label in rec.outputs:
                angles[:, s, j] = fr.linear(rec.outputs[label][span])
        for j, joint in enumerate(("hip", "knee", "ankle")):
            label = ms.moments.get(f"{side}_{joint}")
            if label in rec.outputs:
                moments[:, s, j] = fr.linear(rec.outputs[label][span]) * rec.moment_scale
    return angles, moments


def _height_mass(rec: LabRecording, height_m: float | None, mass_kg: float | None
                 ) -> tuple[float, float]:
    """The subject's height and mass: as given, else the file's; neither: an error."""
    height = height_m or rec.height_m
    mass = mass_kg or rec.mass_kg
    if not height or not mass:
        what = " and ".join(n for n, v in (("height", height), ("mass", mass)) if not v)
        raise LabImportError(f"{rec.source}: the file has no subject {what}; pass "
                             "--height (m) and --mass (kg)")
    return height, mass


def _remove_belt(b: _Body, cop_w: np.ndarray, belt: np.ndarray, frames: int,
                 rate: float) -> np.ndarray:
    """Move the markers and joint centres (in place) and the CoP (returned) with the belt, so
    a treadmill walk becomes an overground one (belt zero: nothing moves)."""
    shift = np.outer(np.arange(frames) / rate, belt)
    b.m = {k: v - shift for k, v in b.m.items()}
    b.hjc = [x - shift for x in b.hjc]
    b.kjc = [x - shift for x in b.kjc]
    b.ajc = [x - shift for x in b.ajc]
    return cop_w - shift[:, None]


def _virtual_imus(b: _Body, g: dict[int, np.ndarray], fr: _Frames, pos_fk: np.ndarray,
                  glob60: np.ndarray, feet_q: list[np.ndarray], ankles: list[np.ndarray]
                  ) -> tuple[np.ndarray, np.ndarray]:
    """imu_ori and imu_acc: measured foot frames and ankle centres; forearms and wrist centres
    from the arm markers (or, without them, the model's)."""
    if b.arms:
        wrists = [fr.linear(_arm_centres(b, s)[2]) for s in range(2)]
        fore_q = [fr.slerp(g[ELBOW[s]]) for s in range(2)]
    else:
        wrists = [pos_fk[:, WRIST[s]] for s in range(2)]
        fore_q = [glob60[:, ELBOW[s]] for s in range(2)]
    imu_ori = rot.quat_normalize(np.stack([fore_q[0], fore_q[1], feet_q[0], feet_q[1]], 1))
    imu_acc = second_difference(np.stack([wrists[0], wrists[1], ankles[0], ankles[1]], 1), FPS)
    return imu_ori, imu_acc


def _joint_centres(b: _Body, fr: _Frames, root60: np.ndarray, ankles: list[np.ndarray]
                   ) -> np.ndarray:
    """truth_joint_pos (n, 24, 3): the marker joint centres, NaN where there are none."""
    joint_pos = np.full((root60.shape[0], NUM_JOINTS, 3), np.nan)
    joint_pos[:, 0] = root60
    for s in range(2):
        joint_pos[:, HIP[s]] = fr.linear(b.hjc[s])
        joint_pos[:, KNEE[s]] = fr.linear(b.kjc[s])
        joint_pos[:, ANKLE[s]] = ankles[s]
        if b.arms:
            sjc, ejc, wjc = _arm_centres(b, s)
            joint_pos[:, SHOULDER[s]] = fr.linear(sjc)
            joint_pos[:, ELBOW[s]] = fr.linear(ejc)
            joint_pos[:, WRIST[s]] = fr.linear(wjc)
    return joint_pos


def _notes(rec: LabRecording, ms: MarkerSet, b: _Body, belt: np.ndarray,
           event_source: str) -> str:
    ground = (f"treadmill, belt {np.hypot(*belt[:2]):.2f} m/s removed" if belt.any()
              else "overground")
    notes = (f"imported from {Path(rec.source.split(' + ')[0]).name} ({ms.name}); {ground}; "
             f"wrists {'from arm markers' if b.arms else 'SYNTHETIC (no arm markers)'}; "
             f"events from {event_source}")
    return notes + "".join(f"; warning: {w}" for w in rec.warnings)


def lab_session(rec: LabRecording, marker_set: str | Path | None = None,
                height_m: float | None = None, mass_kg: float | None = None) -> Session:
    """A session v1 (60 Hz) with virtual wearables and truth arrays from a lab recording."""
    ms = choose_marker_set(rec, marker_set)
    height, mass = _height_mass(rec, height_m, mass_kg)
    required = (*PELVIS_ROLES, *LEG_ROLES)
    missing = [r for r in required if ms.resolve(rec.markers, r) is None]
    if missing:
        raise LabImportError(missing_markers_message(rec, ms, missing))
    span = _valid_span(rec.markers, ms, required)
    b = _Body(rate=rec.rate, m=_roles(rec, ms, span))
    b.trunk = b.has("c7", "t10", "clavicle", "sternum")
    b.head = b.has("head_front", "head_back", "head_left", "head_right")
    b.arms = all(b.has(f"{s}_shoulder", f"{s}_elbow", f"{s}_wrist_radial",
                       f"{s}_wrist_ulnar") for s in SIDES)
    _legs(rec, ms, b, height)
    Tm = b.m["left_heel"].shape[0]
    if Tm / rec.rate < 1.0:
        raise LabImportError(f"{rec.source}: only {Tm / rec.rate:.2f} s of usable markers; "
                             "a session needs at least 1 s")
    t_src = (np.arange(Tm) + span.start) / rec.rate
    plates = _plates_at(rec, t_src)
    marker_contact = (contact_from_events(zeni_events(b), np.arange(Tm) / rec.rate) > 0.5) \
        | still_feet(b)
    fz, cop_w, measured, owner = _feet_on_plates(b, plates, marker_contact,
                                                 [pl.side for pl in rec.plates])
    loaded = measured & (fz > CONTACT_N)
    contact = _merge_contact(marker_contact, loaded, owner, plates, rec.rate)
    belt = _belt_velocity(b, contact)
    cop_w = _remove_belt(b, cop_w, belt, Tm, rec.rate)
    skel = Skeleton(height)
    g = _global_rotations(b)
    for s in range(2):
        g[ANKLE[s]] = flat_foot(g[ANKLE[s]], contact[:, s])
    hip_mid = 0.5 * (b.hjc[0] + b.hjc[1])
    root = hip_mid + rot.quat_apply(g[0], np.broadcast_to(
        -0.5 * (skel.offsets[1] + skel.offsets[2]), hip_mid.shape))
    heading = np.unwrap(progression_heading(root, g[0], rec.rate))
    local = _assemble(b, g, skel, heading)

    n = int(math.floor((Tm - 1) / rec.rate * FPS + 1e-6)) + 1
    fr = _Frames(times=np.arange(n) / FPS, src=np.arange(n) / FPS * rec.rate)
    root60 = fr.linear(root)
    local60 = rot.quat_normalize(fr.slerp(local))
    pos_fk, glob60 = skel.fk(local60, root60)
    feet_q = [fr.slerp(g[ANKLE[s]]) for s in range(2)]
    ankles = [fr.linear(b.ajc[s]) for s in range(2)]
    imu_ori, imu_acc = _virtual_imus(b, g, fr, pos_fk, glob60, feet_q, ankles)
    contact60 = fr.nearest(contact)
    measured60 = fr.nearest(measured)
    fz60 = fr.linear(fz)
    com = fr.linear(b.m["centre_of_mass"]) if "centre_of_mass" in b.m else root60
    grf, cop = _insoles(skel, mass, contact60, measured60, fz60,
                        np.stack([fr.nearest(cop_w[:, s]) for s in range(2)], 1), com,
                        feet_q, ankles)
    events, truth_contact, event_source = _truth_events(rec, span, fr, contact60)
    joint_pos = _joint_centres(b, fr, root60, ankles)
    lab_angles, lab_moments = _lab_outputs(rec, ms, span, fr)
    truth = {
        "truth_root_pos": root60,
        "truth_joint_pos": joint_pos,
        "truth_joint_quat": local60,
        "truth_contact": truth_contact,
        "truth_grf": np.where(measured60, fz60, np.nan),
        "truth_events": np.array(events, dtype=float).reshape(-1, 3),
        "truth_lab_angles": lab_angles,
        "truth_lab_moments": lab_moments,
        "truth_belt_velocity": belt,
    }
    coverage = [round(100.0 * float(measured60[contact60[:, s], s].mean()), 1)
                if contact60[:, s].any() else 0.0 for s in range(2)]
    devices = _devices(ms, b, coverage)
    meta = SessionMeta(subject=Subject(height_m=float(height), mass_kg=float(mass)),
                       sample_rate_hz=FPS, devices=devices,
                       notes=_notes(rec, ms, b, belt, event_source))
    return Session(time=fr.times, imu_ori=imu_ori, imu_acc=imu_acc, insole_grf=grf,
                   insole_cop=cop, insole_contact=contact60.astype(float), meta=meta,
                   truth=truth)


def _insoles(skel: Skeleton, mass: float, contact: np.ndarray, measured: np.ndarray,
             fz: np.ndarray, cop_w: np.ndarray, com: np.ndarray, feet_q: list[np.ndarray],
             ankles: list[np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
    """vGRF (T, 2) and insole-frame CoP (T, 2, 2) at 60 Hz: the plates' where they measure a
    foot, the contact + body-weight model elsewhere."""
    total = np.maximum(mass * (GRAVITY + second_difference(com[:, 2], FPS)), 0.0)
    total = np.where(contact.any(axis=1), total, 0.0)
    grf = np.where(measured, fz, split_grf(total, contact, com, np.stack(ankles, 1), FPS))
    cop = insole_cop(skel, contact, FPS)
    for s in range(2):
        ok = measured[:, s] & np.isfinite(cop_w[:, s, 0]) & (fz[:, s] > CONTACT_N)
        local = rot.quat_apply(rot.quat_conj(feet_q[s]), cop_w[:, s] - ankles[s])
        cop[ok, s, 0] = local[ok, 0]
        cop[ok, s, 1] = (1.0 if s == 0 else -1.0) * local[ok, 1]  # y lateral
        cop[measured[:, s] & ~ok, s] = 0.0
    return grf, cop


def _truth_events(rec: LabRecording, span: slice, fr: _Frames, contact: np.ndarray
                  ) -> tuple[list[tuple[float, int, int]], np.ndarray, str]:
    """Events (t, side, IC/TO) within the session, the contact they imply (T, 2) and where
    they come from: the lab's events, else the imported contact's edges."""
    t_end = fr.times[-1]
    events = [(t - span.start / rec.rate, s, k) for t, s, k in rec.events]
    events = [e for e in events if 0.0 <= e[0] <= t_end]
    if events:
        ev = {side: SideEvents(np.array([t for t, s, k in events if s == i and k == IC]),
                               np.array([t for t, s, k in events if s == i and k == TO]))
              for i, side in enumerate(SIDES)}
        return events, contact_from_events(ev, fr.times), "the lab's events"
    n = contact.shape[0]
    for s in range(2):
        for a, e in contact_runs(contact[:, s]):
            if a > 0:
                events.append(((a - 0.5) / FPS, s, IC))
            if e < n - 1:
                events.append(((e + 0.5) / FPS, s, TO))
    return sorted(events), contact.astype(float), ("plate forces where measured, markers "
                                                    "(Zeni) elsewhere")


def _devices(ms: MarkerSet, b: _Body, coverage: list[float]) -> dict[str, dict[str, Any]]:
    out: dict[str, dict[str, Any]] = {}
    for s, side in enumerate(SIDES):
        if b.arms:
            out[f"{side}_wrist"] = {"model": f"virtual IMU from {ms.name} arm markers, "
                                             "calibrated onto the model arm",
                                    "synthetic": False}
        else:
            out[f"{side}_wrist"] = {
                "model": "SYNTHETIC wrist IMU: no arm markers; forearm of the procedural "
                         "upper-body model on the measured pelvis, shoulder flexion "
                         f"{ARM_SWING_GAIN} x the opposite hip's flexion",
                "synthetic": True}
        out[f"{side}_foot"] = {"model": f"virtual IMU from {ms.name} foot markers",
                               "synthetic": False}
        out[side] = {"model": "virtual insole: force plates where the foot is on one, a "
                              "contact + body-weight model elsewhere",
                     "plate_coverage_pct": coverage[s]}
    return out


def import_c3d(path: str | Path, out: str | Path, *, height_m: float | None = None,
               mass_kg: float | None = None, marker_set: str | Path | None = None,
               up: str | None = None) -> Session:
    """Read a C3D file, build its session and write it to `out` (.npz)."""
    session = lab_session(read_c3d(path, up=up), marker_set, height_m, mass_kg)
    write_session(session, out)
    return session


def import_opensim(trc: str | Path, mot: str | Path, out: str | Path, *,
                   height_m: float | None = None, mass_kg: float | None = None,
                   marker_set: str | Path | None = None, up: str | None = None,
                   loads: str | Path | None = None) -> Session:
    """Read an OpenSim .trc + .mot pair (and an optional ExternalLoads .xml), build its
    session and write it to `out` (.npz)."""
    session = lab_session(read_opensim(trc, mot, up=up, loads=loads), marker_set, height_m,
                          mass_kg)
    write_session(session, out)
    return session
