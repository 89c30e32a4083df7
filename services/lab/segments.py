"""Marker → SMPL segment building blocks, at the lab's rate: marker gaps filled (linear, up to
MAX_GAP_S) and low-passed; joint centres (hip: Harrington et al. 2007 regression on the pelvis;
knee / ankle: the lab model's centres, else the epicondyle / malleolus midpoint, else Plug-in
Gait's chord construction with the knee / ankle width); segment frames from marker triads
(pelvis ASIS/PSIS, thigh and shank about the knee axis, foot heel→toe levelled flat at
mid-stance (`flat_foot`), thorax, head, upper arm and forearm with the wrist bar), each as the
rotation of the SMPL body from its rest pose. Measured arms are calibrated like a real watch
onto the model's arm (`calibrate_to`: with no standing trial in a lab file, the constant
mounting rotation is taken from the whole recording's mean pose); without arm markers
(lower-limb sets) the arms are those of the procedural generator's upper-body model
(services.motion.upper_body) hung on the measured pelvis, swinging in the sagittal plane with
the shoulder flexion at ARM_SWING_GAIN times the opposite hip's flexion about its mean.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from services.analysis.clinical_angles import cardan_yxz
from services.analysis.events import SIDES
from services.body import rotations as rot
from services.body.skeleton import NUM_JOINTS, Skeleton, local_from_global
from services.formats.bvh import euler_angles
from services.lab.geometry import (
    ANKLE,
    ELBOW,
    EZ,
    HIP,
    KNEE,
    REST,
    SHOULDER,
    TOE,
    WRIST,
    _frame,
    _segment_quat,
    unit,
)
from services.lab.marker_set import MarkerSet
from services.lab.recording import LabImportError, LabRecording
from services.motion.upper_body import upper_body
from services.signals import contact_runs, lowpass

MARKER_RADIUS_M = 0.007
KNEE_WIDTH_FRAC = 0.060  # default knee width / height when the file has none
ANKLE_WIDTH_FRAC = 0.040
SHOULDER_OFFSET_M = 0.05
MARKER_LOWPASS_HZ = 10.0
FLAT_QUANTILE = 0.3
ARM_SWING_GAIN = 0.5
TRUNK_LEAN_RAD = math.radians(4.0)
MAX_GAP_S = 0.5


# ---------------------------------------------------------------- gap filling, filtering


def _fill(x: np.ndarray, rate: float, name: str) -> np.ndarray:
    """Gaps (NaN) filled by linear interpolation; ends held. Raises on gaps over MAX_GAP_S."""
    x = np.array(x, dtype=np.float64)
    ok = np.isfinite(x).all(axis=1)
    if ok.all():
        return x
    if ok.sum() < 2:
        raise LabImportError(f"marker {name} is missing in almost every frame")
    bad = contact_runs(~ok)
    inner = [(a, b) for a, b in bad if a > 0 and b < len(ok) - 1]
    if any((b - a + 1) / rate > MAX_GAP_S for a, b in inner):
        raise LabImportError(f"marker {name} has a gap longer than {MAX_GAP_S} s")
    idx = np.arange(len(x))
    return np.stack([np.interp(idx, idx[ok], x[ok, k]) for k in range(3)], -1)


def _valid_span(markers: dict[str, np.ndarray], ms: MarkerSet, roles: tuple[str, ...]) -> slice:
    """The frames where every required role's markers are present (leading / trailing gaps
    cut off)."""
    ok = None
    for r in roles:
        v = ms.resolve(markers, r)
        if v is None:
            continue
        good = np.isfinite(v).all(axis=1)
        ok = good if ok is None else ok & good
    if ok is None or not ok.any():
        raise LabImportError("the required markers are never all visible")
    idx = np.flatnonzero(ok)
    return slice(int(idx[0]), int(idx[-1]) + 1)


# ---------------------------------------------------------------- building blocks


@dataclass
class _Body:
    """Per-frame marker geometry at the lab's rate (m, our world)."""

    rate: float
    m: dict[str, np.ndarray]  # role → (T, 3)
    hjc: list[np.ndarray] = field(default_factory=list)
    kjc: list[np.ndarray] = field(default_factory=list)
    ajc: list[np.ndarray] = field(default_factory=list)
    knee_axis: list[np.ndarray] = field(default_factory=list)  # pointing to the subject's left
    pelvis: np.ndarray | None = None  # (T, 3, 3)
    arms: bool = False
    trunk: bool = False
    head: bool = False

    def has(self, *roles: str) -> bool:
        return all(r in self.m for r in roles)


def _roles(rec: LabRecording, ms: MarkerSet, span: slice) -> dict[str, np.ndarray]:
    out = {}
    for role in ms.roles:
        v = ms.resolve(rec.markers, role)
        if v is not None:
            v = _fill(v[span], rec.rate, role)
            out[role] = lowpass(v, rec.rate, MARKER_LOWPASS_HZ)
    for role in ms.joint_centres:
        v = ms.resolve(rec.markers, role, ms.joint_centres)
        if v is not None and np.isfinite(v[span]).all(axis=1).mean() > 0.9:
            out[f"jc_{role}"] = lowpass(_fill(v[span], rec.rate, role), rec.rate,
                                        MARKER_LOWPASS_HZ)
    for cand in ms.centre_of_mass:
        com = rec.markers.get(cand)
        if com is not None and np.isfinite(com[span]).all(axis=1).mean() > 0.9:
            out["centre_of_mass"] = lowpass(_fill(com[span], rec.rate, cand), rec.rate,
                                            MARKER_LOWPASS_HZ)
            break
    return out


def _param(rec: LabRecording, ms: MarkerSet, key: str, default: float) -> float:
    label = ms.parameters.get(key)
    v = rec.parameters.get(label) if label else None
    return v / 1000.0 if v is not None and v > 0 else default


def _chord(proximal: np.ndarray, wand: np.ndarray, lateral: np.ndarray, offset: float,
           left: np.ndarray, side: int) -> tuple[np.ndarray, np.ndarray]:
    """Plug-in Gait's chord construction: the joint centre `offset` medial of the lateral
    marker, in the plane of (proximal centre, wand, lateral marker), with the line to the
    proximal centre perpendicular to the offset. `left` (T, 3) is the pelvis's left axis,
    which fixes which way is lateral. Returns the centre and its left-pointing axis."""
    normal = unit(np.cross(wand - proximal, lateral - proximal))
    out = 1.0 if side == 0 else -1.0  # lateral is +left for the left leg
    jc = lateral - offset * out * left
    axis = left
    for _ in range(4):
        axis = unit(np.cross(normal, unit(proximal - jc)))
        axis = axis * np.sign((axis * left).sum(-1, keepdims=True) + 1e-12)
        jc = lateral - offset * out * axis
    return jc, axis


def _chord_centre(rec: LabRecording, ms: MarkerSet, b: _Body, s: int, joint: str, wand: str,
                  proximal: np.ndarray, lateral: np.ndarray,
                  default_width: float) -> tuple[np.ndarray, np.ndarray]:
    """The chord construction of side `s`'s `joint` (knee, ankle) from its lateral marker,
    the wand marker of the segment above (else a point ahead of the proximal centre) and the
    joint's width (the recording's parameter that the marker set names
    `{side}_{joint}_width`, else `default_width`)."""
    side = SIDES[s]
    width = _param(rec, ms, f"{side}_{joint}_width", default_width)
    point = b.m.get(f"{side}_{wand}", proximal + 0.1 * b.pelvis[..., 0])
    return _chord(proximal, point, lateral, 0.5 * width + MARKER_RADIUS_M, b.pelvis[..., 1], s)


def _legs(rec: LabRecording, ms: MarkerSet, b: _Body, height: float) -> None:
    m = b.m
    asis_l, asis_r, sac = m["left_asis"], m["right_asis"], m["sacrum"]
    mid = 0.5 * (asis_l + asis_r)
    b.pelvis = _frame(asis_l - asis_r, mid - sac, 1, 0)
    pw = np.linalg.norm(asis_l - asis_r, axis=-1, keepdims=True)
    pd = np.linalg.norm(mid - sac, axis=-1, keepdims=True)
    for s, side in enumerate(SIDES):
        sign = 1.0 if s == 0 else -1.0
        if f"jc_{side}_hip" in m:
            hjc = m[f"jc_{side}_hip"]
        else:  # Harrington et al. (2007), pelvis frame, metres
            local = np.concatenate([-0.24 * pd - 0.0099, sign * (0.33 * pw + 0.0073),
                                    -0.30 * pw - 0.0109], axis=-1)
            hjc = mid + np.einsum("tij,tj->ti", b.pelvis, local)
        b.hjc.append(hjc)
        knee, ankle = m[f"{side}_knee"], m[f"{side}_ankle"]
        medial = m.get(f"{side}_knee_medial")
        if f"jc_{side}_knee" in m:  # the lab model's centre; its flexion axis runs laterally
            kjc = m[f"jc_{side}_knee"]
            kax = unit(knee - (kjc if medial is None else medial)) * sign
        elif medial is not None:
            kjc = 0.5 * (knee + medial)
            kax = unit(knee - medial) * sign
        else:
            kjc, kax = _chord_centre(rec, ms, b, s, "knee", "thigh", hjc, knee,
                                     KNEE_WIDTH_FRAC * height)
        b.kjc.append(kjc)
        b.knee_axis.append(kax)
        if f"jc_{side}_ankle" in m:
            ajc = m[f"jc_{side}_ankle"]
        elif f"{side}_ankle_medial" in m:
            ajc = 0.5 * (ankle + m[f"{side}_ankle_medial"])
        else:
            ajc, _ = _chord_centre(rec, ms, b, s, "ankle", "tibia", kjc, ankle,
                                   ANKLE_WIDTH_FRAC * height)
        b.ajc.append(ajc)


def _ankle_axis(b: _Body, s: int) -> np.ndarray:
    side = SIDES[s]
    sign = 1.0 if s == 0 else -1.0
    if b.has(f"{side}_ankle_medial"):
        return unit(b.m[f"{side}_ankle"] - b.m[f"{side}_ankle_medial"]) * sign
    return unit(b.m[f"{side}_ankle"] - b.ajc[s]) * sign


def _global_rotations(b: _Body) -> dict[int, np.ndarray]:
    """Global SMPL rotations (T, 4) of the bodies the markers give."""
    g: dict[int, np.ndarray] = {0: rot.matrix_to_quat(b.pelvis)}
    for s, side in enumerate(SIDES):
        g[HIP[s]] = _segment_quat(_frame(b.hjc[s] - b.kjc[s], b.knee_axis[s], 2, 1),
                                  REST["thigh"][s])
        g[KNEE[s]] = _segment_quat(_frame(b.kjc[s] - b.ajc[s], b.knee_axis[s], 2, 1),
                                   REST["shank"][s])
        foot = b.m[f"{side}_toe"] - b.m[f"{side}_heel"]
        g[ANKLE[s]] = _segment_quat(_frame(foot, _ankle_axis(b, s), 0, 1), REST["foot"][s])
    if b.trunk:
        up = (0.5 * (b.m["c7"] + b.m["clavicle"]) - 0.5 * (b.m["t10"] + b.m["sternum"]))
        fwd = 0.5 * (b.m["clavicle"] + b.m["sternum"]) - 0.5 * (b.m["c7"] + b.m["t10"])
        g[9] = rot.matrix_to_quat(_frame(up, fwd, 2, 0))
    if b.head:
        g[15] = rot.matrix_to_quat(_frame(b.m["head_front"] - b.m["head_back"],
                                          b.m["head_left"] - b.m["head_right"], 0, 1))
    if b.arms:
        for s, side in enumerate(SIDES):
            radial = b.m[f"{side}_wrist_radial"] - b.m[f"{side}_wrist_ulnar"]
            sjc, ejc, wjc = _arm_centres(b, s)
            g[SHOULDER[s]] = _segment_quat(_frame(ejc - sjc, radial, 1, 0),
                                           REST["upper_arm"][s])
            g[ELBOW[s]] = _segment_quat(_frame(wjc - ejc, radial, 1, 0), REST["forearm"][s])
    return g


def _arm_centres(b: _Body, s: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Shoulder (below the shoulder marker along the thorax's up axis), elbow (the elbow
    marker) and wrist (midpoint of the wrist bar) centres."""
    side = SIDES[s]
    up = unit(0.5 * (b.m["c7"] + b.m["clavicle"]) - 0.5 * (b.m["t10"] + b.m["sternum"])) \
        if b.trunk else np.broadcast_to(EZ, b.m[f"{side}_shoulder"].shape)
    sjc = b.m[f"{side}_shoulder"] - (SHOULDER_OFFSET_M + MARKER_RADIUS_M) * up
    wjc = 0.5 * (b.m[f"{side}_wrist_radial"] + b.m[f"{side}_wrist_ulnar"])
    return sjc, b.m[f"{side}_elbow"], wjc


def flat_foot(q: np.ndarray, contact: np.ndarray) -> np.ndarray:
    """Foot rotations (T, 4) with a constant correction so that the foot is flat (its tilt,
    heading removed, is zero) in foot-flat: the FLAT_QUANTILE least rotating frames of each
    stance in `contact` (T,). The markers' heel–toe / malleolar axes are not quite the sole's,
    as Plug-in Gait's static 'foot flat' offsets allow for."""
    tilt = rot.quat_mul(rot.quat_conj(rot.heading_quat(q)), q)
    spin = np.linalg.norm(rot.angular_velocity(q, 1.0), axis=-1)
    mids: list[int] = []
    for a, e in contact_runs(contact):
        if e - a < 8:
            continue
        run = np.arange(a, e + 1)
        mids += run[spin[run] <= np.quantile(spin[run], FLAT_QUANTILE)].tolist()
    if len(mids) < 5:
        return q
    t = tilt[mids]
    t = np.where((t @ t[0])[:, None] < 0, -t, t)
    c = rot.quat_normalize(t.mean(axis=0))
    return rot.quat_normalize(rot.quat_mul(q, rot.quat_conj(c)))


def calibrate_to(measured: np.ndarray, reference: np.ndarray) -> np.ndarray:
    """measured (T, 4) times the constant segment-frame rotation c that puts its mean on the
    reference's: c = mean(measured⁻¹ · reference). A real watch is calibrated in a standing
    pose onto the model's; a lab file has no standing trial, so the whole recording's mean
    pose relative to the model arm (hung on the same measured pelvis) stands in for it."""
    d = rot.quat_mul(rot.quat_conj(measured), reference)
    d = np.where((d @ d[0])[:, None] < 0, -d, d)
    return rot.quat_normalize(rot.quat_mul(measured, rot.quat_normalize(d.mean(axis=0))))


def _split(q: np.ndarray, n: int) -> np.ndarray:
    """A rotation's n-th root (same axis, angle / n)."""
    return rot.axis_angle_to_quat(rot.quat_to_axis_angle(q) / n)


def _assemble(b: _Body, g: dict[int, np.ndarray], skel: Skeleton,
              heading: np.ndarray) -> np.ndarray:
    """Local SMPL rotations (T, 24, 4): the measured bodies, the upper-body model elsewhere.
    Measured arms are calibrated onto the model's (`calibrate_to`); their rotations in `g`
    are replaced by the calibrated ones."""
    T = g[0].shape[0]
    glob = np.tile(rot.identity_quat((NUM_JOINTS,)), (T, 1, 1))
    for j in (0, *HIP, *KNEE, *ANKLE):
        glob[:, j] = g[j]
    glob[:, TOE[0]], glob[:, TOE[1]] = g[ANKLE[0]], g[ANKLE[1]]
    local = local_from_global(glob)
    rel = rot.quat_mul(rot.quat_conj(rot.quat_about_z(heading)), g[0])
    zxy = euler_angles(rel, "ZXY")  # pelvis = Rz(heading + rot) · Rx(roll) · Ry(tilt)
    hip_flex = [-cardan_yxz(local[:, HIP[s]])[:, 0] for s in range(2)]
    ch = {"rot": zxy[:, 0], "roll": zxy[:, 1], "tilt": zxy[:, 2],
          "lean": np.full(T, TRUNK_LEAN_RAD), "side_lean": np.zeros(T),
          "arm_l": ARM_SWING_GAIN * (hip_flex[1] - hip_flex[1].mean()),
          "arm_r": ARM_SWING_GAIN * (hip_flex[0] - hip_flex[0].mean())}
    upper_body(local, g[0], heading, ch)
    if 9 in g:  # measured thorax: the pelvis→thorax rotation shared by the three spine joints
        third = _split(rot.quat_mul(rot.quat_conj(g[0]), g[9]), 3)
        for j in (3, 6, 9):
            local[:, j] = third
    thorax = rot.quat_mul(rot.quat_mul(rot.quat_mul(g[0], local[:, 3]), local[:, 6]),
                          local[:, 9])
    if 15 in g:
        half = _split(rot.quat_mul(rot.quat_conj(thorax), g[15]), 2)
        local[:, 12] = local[:, 15] = half
    if SHOULDER[0] in g:
        for s in range(2):
            collar = rot.quat_mul(thorax, local[:, 13 + s])
            model_ua = rot.quat_mul(collar, local[:, SHOULDER[s]])
            model_fa = rot.quat_mul(model_ua, local[:, ELBOW[s]])
            upper = calibrate_to(g[SHOULDER[s]], model_ua)
            fore = calibrate_to(g[ELBOW[s]], model_fa)
            g[SHOULDER[s]], g[ELBOW[s]] = upper, fore
            local[:, SHOULDER[s]] = rot.quat_mul(rot.quat_conj(collar), upper)
            local[:, ELBOW[s]] = rot.quat_mul(rot.quat_conj(upper), fore)
            local[:, WRIST[s]] = rot.identity_quat((T,))
    return rot.quat_normalize(local)
