"""Clinical gait analysis of one run: events, spatio-temporal parameters, symmetry, and joint
angle / moment curves over the gait cycle.

`analyse(arrays, subject)` takes the RESULT arrays (fps, root_pos T×3, joint_quat T×24×4
local, joint_pos T×24×3, contact T×2; optionally torque T×23×3, grf T×2×3, source T) and
returns a JSON-able dict.

Definitions (per side; a stride runs from one initial contact (IC) of a foot to its next):
* events from the contact signal (`events.detect_events`);
* a stride counts when it lasts MIN/MAX_STRIDE_S, holds exactly one toe off (TO) of its foot
  and one IC of the other, the pelvis moves forward along its own heading (no side or
  backward steps), turns less than MAX_TURN_DEG, and is not gait initiation or termination
  (the pelvis over a stride-long window before or after it, where the recording has one, is
  not more than MAX_SPEED_CHANGE slower);
* walking speed: horizontal pelvis displacement over the stride / stride time;
* stride length: horizontal distance between the foot's ankle positions at the two ICs;
  step length / width: the ankle at this foot's IC against the other ankle at its preceding
  IC, along / across the stride's progression direction; step time: from that other IC;
* cadence: steps per minute, 120 / stride time;
* stance, swing, double- and single-support: % of the stride;
* symmetry index: 100·(L − R) / ((L + R) / 2), % (positive: left larger);
* a walk with no full stride (a short lab trial): speed, cadence, step time, length and width
  from its steps and the pelvis (`steps`); `methods` says for each value whether it comes
  from strides, steps or the pelvis, and the stride-only values stay empty;
* curves: joint angles (clinical_angles) and moments per kg (from the torques, simulated
  frames only) at 101 samples over 0–100 % of the stride, mean ± SD across strides per side;
  vertical GRF in % body weight likewise.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from services.analysis import clinical_angles as ca
from services.analysis.events import SIDES, SideEvents, clean_contact, detect_events
from services.body import rotations as rot
from services.body.skeleton import (
    FOOT_JOINTS,
    NUM_JOINTS,
    PARENTS,
    REST_OFFSETS,
    TEMPLATE_HEIGHT_M,
)
from services.result import SubjectSize
from services.result.spill import row_chunks
from services.signals import GRAVITY, contact_runs

CYCLE_SAMPLES = 101
MIN_STRIDE_S, MAX_STRIDE_S = 0.5, 3.0
MAX_TURN_DEG = 20.0
MAX_SPEED_CHANGE = 0.20
MIN_FORWARD_FRACTION = 0.8
MIN_STRIDE_M = 0.1
SPATIOTEMPORAL = (
    "speed_mps", "cadence_spm", "stride_time_s", "step_time_s", "stride_length_m",
    "step_length_m", "step_width_m", "stance_pct", "swing_pct", "double_support_pct",
    "single_support_pct",
)
METHODS = {  # how a spatio-temporal value was obtained
    "strides": "mean over the accepted strides",
    "steps": "from the steps (initial contacts of alternating feet): no full stride",
    "pelvis": "pelvis displacement from the first to the last gait event: no full stride",
}
SYMMETRY_KEYS = ("step_length_m", "step_time_s", "stance_pct", "swing_pct", "stride_length_m",
                 "single_support_pct")


@dataclass
class Stride:
    """One accepted stride of one foot, with its parameters."""

    side: int
    t0: float
    t1: float
    toe_off: float
    heading: float  # progression direction, rad from +x
    values: dict[str, float]


def estimate_height_m(joint_pos: np.ndarray) -> float:
    """Standing height (m) of the SMPL skeleton whose joint positions (T, 24, 3) these are:
    the median ratio of its bone lengths to the template's, times the template height."""
    p = np.asarray(joint_pos, dtype=np.float64)
    if p.ndim != 3 or p.shape[1:] != (NUM_JOINTS, 3):
        raise ValueError(f"joint_pos has shape {p.shape}; expected (T, {NUM_JOINTS}, 3)")
    ratios = []
    for j in range(1, NUM_JOINTS):
        rest = float(np.linalg.norm(REST_OFFSETS[j]))
        if rest > 0.05:
            bone = np.linalg.norm(p[:, j] - p[:, PARENTS[j]], axis=-1)
            ratios.append(float(np.nanmedian(bone)) / rest)
    return float(np.nanmedian(ratios) * TEMPLATE_HEIGHT_M)


_CONVERTED_WHERE_USED = ("joint_pos", "joint_quat", "torque")


def _check(arrays: Mapping[str, Any]) -> dict[str, np.ndarray]:
    missing = [k for k in ("fps", "root_pos", "joint_quat", "joint_pos", "contact")
               if k not in arrays]
    if missing:
        raise ValueError("gait analysis needs the RESULT arrays " + ", ".join(missing))
    # float64 copies of the small arrays; the pose and torques are converted where used, for
    # the joints used (whole float64 copies of a long session's would be hundreds of MB)
    a = {k: np.asarray(v) if k in _CONVERTED_WHERE_USED else np.asarray(v, dtype=np.float64)
         for k, v in arrays.items()}
    fps = float(a["fps"].reshape(-1)[0])
    if not fps > 0:
        raise ValueError(f"fps={fps} must be positive")
    T = a["root_pos"].shape[0]
    want = {"root_pos": (T, 3), "joint_quat": (T, NUM_JOINTS, 4),
            "joint_pos": (T, NUM_JOINTS, 3), "contact": (T, 2),
            "torque": (T, NUM_JOINTS - 1, 3), "grf": (T, 2, 3), "source": (T,)}
    for k, shape in want.items():
        if k in a and a[k].shape != shape:
            raise ValueError(f"{k} has shape {a[k].shape}; expected {shape}")
    if T < 3:
        raise ValueError(f"gait analysis needs at least 3 frames, got {T}")
    for k in ("root_pos", "joint_quat", "contact"):
        if not all(np.isfinite(c).all() for c in row_chunks(a[k])):
            raise ValueError(f"{k} has non-finite values")
    return a


def _interp(x: np.ndarray, fps: float, t: np.ndarray | float) -> np.ndarray:
    """Linear interpolation of per-frame x (T, …) at times t (s)."""
    T = x.shape[0]
    f = np.clip(np.asarray(t, dtype=float) * fps, 0.0, T - 1.0)
    i0 = np.clip(np.floor(f).astype(int), 0, T - 2)
    w = (f - i0).reshape(np.shape(f) + (1,) * (x.ndim - 1))
    return x[i0] * (1.0 - w) + x[i0 + 1] * w


def recovered_stretches(source: np.ndarray) -> int:
    """Runs of recovered frames (source > 0.5) in a RESULT's `source`. Falls within a second
    of each other share one run (the second's recovery reaches back before the first reset),
    so this counts at most the falls."""
    return len(contact_runs(np.asarray(source) > 0.5))


def _wrap(a: float) -> float:
    return float((a + math.pi) % (2 * math.pi) - math.pi)


def _steady(root: np.ndarray, fps: float, t0: float, t1: float, speed: float) -> bool:
    """False for gait initiation or termination: the pelvis over the stride-long window just
    before (or after) the stride, where the recording has it, is more than MAX_SPEED_CHANGE
    slower than over the stride."""
    dur, end = t1 - t0, (root.shape[0] - 1) / fps
    for a, b in ((t0 - dur, t0), (t1, t1 + dur)):
        if a >= 0.0 and b <= end:
            v = float(np.hypot(*(_interp(root, fps, b)[:2] - _interp(root, fps, a)[:2]))) / dur
            if v < (1.0 - MAX_SPEED_CHANGE) * speed:
                return False
    return True


def _strides(a: dict[str, np.ndarray], fps: float, ev: dict[str, SideEvents],
             contact: np.ndarray) -> list[Stride]:
    root = a["root_pos"]
    ankles = a["joint_pos"][:, list(FOOT_JOINTS)].astype(np.float64)
    pelvis_heading = np.unwrap(rot.heading_angle(a["joint_quat"][:, 0].astype(np.float64)))
    out: list[Stride] = []
    T = root.shape[0]
    for s, side in enumerate(SIDES):
        ics, tos = ev[side].initial_contact, ev[side].toe_off
        other = ev[SIDES[1 - s]]
        for t0, t1 in zip(ics[:-1], ics[1:], strict=True):
            dur = t1 - t0
            to_in = tos[(tos > t0) & (tos < t1)]
            ic_o = other.initial_contact[(other.initial_contact > t0)
                                         & (other.initial_contact < t1)]
            if not MIN_STRIDE_S <= dur <= MAX_STRIDE_S or len(to_in) != 1 or len(ic_o) != 1:
                continue
            p0, p1 = (_interp(root, fps, x)[:2] for x in (t0, t1))
            disp = p1 - p0
            dist = float(np.hypot(*disp))
            if dist < MIN_STRIDE_M:
                continue
            direction = math.atan2(disp[1], disp[0])
            h0, h1, hm = (float(_interp(pelvis_heading, fps, x))
                          for x in (t0, t1, 0.5 * (t0 + t1)))
            if abs(math.degrees(_wrap(h1 - h0))) > MAX_TURN_DEG:
                continue
            if math.cos(_wrap(direction - hm)) < MIN_FORWARD_FRACTION:
                continue
            speed = dist / dur
            if not _steady(root, fps, t0, t1, speed):
                continue
            u = np.array([math.cos(direction), math.sin(direction)])
            n = np.array([-u[1], u[0]])
            a0 = _interp(ankles[:, s], fps, t0)[:2]
            a1 = _interp(ankles[:, s], fps, t1)[:2]
            prev_o = other.initial_contact[other.initial_contact < t1]
            t_o = float(prev_o[-1])
            step_vec = a1 - _interp(ankles[:, 1 - s], fps, t_o)[:2]
            f0, f1 = int(math.ceil(t0 * fps)), min(T, int(math.ceil(t1 * fps)))
            c = contact[f0:f1]
            frames = max(1, f1 - f0)
            both = float((c[:, 0] & c[:, 1]).sum()) / frames
            single = float((c[:, s] & ~c[:, 1 - s]).sum()) / frames
            stance = (float(to_in[0]) - t0) / dur
            out.append(Stride(side=s, t0=float(t0), t1=float(t1), toe_off=float(to_in[0]),
                              heading=direction, values={
                "speed_mps": speed,
                "cadence_spm": 120.0 / dur,
                "stride_time_s": dur,
                "step_time_s": float(t1 - t_o),
                "stride_length_m": float(np.hypot(*(a1 - a0))),
                "step_length_m": float(step_vec @ u),
                "step_width_m": float(abs(step_vec @ n)),
                "stance_pct": 100.0 * stance,
                "swing_pct": 100.0 * (1.0 - stance),
                "double_support_pct": 100.0 * both,
                "single_support_pct": 100.0 * single,
            }))
    return out


def _finite(x: float) -> float | None:
    return round(float(x), 4) if x is not None and math.isfinite(x) else None


def _summary(strides: list[Stride]) -> dict[str, Any]:
    if not strides:
        return {"n_strides": 0, **dict.fromkeys(SPATIOTEMPORAL),
                "sd": dict.fromkeys(SPATIOTEMPORAL)}
    vals = {k: np.array([s.values[k] for s in strides]) for k in SPATIOTEMPORAL}
    out: dict[str, Any] = {"n_strides": len(strides)}
    out |= {k: _finite(float(v.mean())) for k, v in vals.items()}
    out["cadence_spm"] = _finite(120.0 / float(vals["stride_time_s"].mean()))
    out["sd"] = {k: _finite(float(v.std(ddof=1))) if len(v) > 1 else None
                 for k, v in vals.items()}
    return out


def _symmetry(left: dict[str, Any], right: dict[str, Any]) -> dict[str, float | None]:
    out: dict[str, float | None] = {}
    for k in SYMMETRY_KEYS:
        lv, rv = left.get(k), right.get(k)
        if lv is None or rv is None or abs(lv + rv) < 1e-9:
            out[k] = None
        else:
            out[k] = _finite(100.0 * (lv - rv) / (0.5 * (lv + rv)))
    return out


def _cycle(series: np.ndarray, fps: float, s: Stride, first_frame: int = 0) -> np.ndarray:
    """series (frames from first_frame on) at the stride's 101 cycle samples."""
    t = s.t0 + np.linspace(0.0, 1.0, CYCLE_SAMPLES) * (s.t1 - s.t0)
    return _interp(series, fps, t - first_frame / fps)


def _window(s: Stride, fps: float, T: int) -> slice:
    return slice(max(0, int(s.t0 * fps) - 1), min(T, int(math.ceil(s.t1 * fps)) + 2))


def _pelvis_cycle(pelvis_quat: np.ndarray, fps: float, s: Stride, side: str,
                  comp: int) -> np.ndarray:
    w = _window(s, fps, pelvis_quat.shape[0])
    q = pelvis_quat[w]
    ang = ca.pelvis_angles(q, np.full(q.shape[0], s.heading))[side][:, comp]
    return _cycle(ang, fps, s, w.start)


def _mean_sd(cycles: list[np.ndarray]) -> dict[str, Any]:
    if not cycles:
        return {"n": 0, "mean": None, "sd": None}
    x = np.stack(cycles)
    sd = x.std(axis=0, ddof=1) if len(cycles) > 1 else np.zeros_like(x[0])
    return {"n": len(cycles), "mean": [_finite(v) for v in x.mean(axis=0)],
            "sd": [_finite(v) for v in sd]}


def _curves(a: dict[str, np.ndarray], fps: float, strides: list[Stride],
            mass: float | None) -> tuple[dict[str, Any], dict[str, Any] | None, dict | None]:
    local = a["joint_quat"]
    angles = ca.joint_angles(local)
    curves: dict[str, Any] = {}
    for joint, comps in ca.ANGLE_COMPONENTS.items():
        curves[joint] = {}
        for c, comp in enumerate(comps):
            curves[joint][comp] = {}
            for s, side in enumerate(SIDES):
                mine = [st for st in strides if st.side == s]
                if joint == "pelvis":
                    cyc = [_pelvis_cycle(local[:, 0], fps, st, side, c) for st in mine]
                else:
                    cyc = [_cycle(angles[joint][side][:, c], fps, st) for st in mine]
                curves[joint][comp][side] = _mean_sd(cyc)
    moments = None
    # a stretch at a time (a spilled RESULT's torques are not made resident whole); NaN
    # anywhere still gives no moments
    if "torque" in a and mass is not None and np.max(
            [np.abs(c).max() for c in row_chunks(a["torque"])]) > 0:
        m = ca.joint_moments(a["torque"], local, mass)
        simulated = a["source"] < 0.5 if "source" in a else np.ones(local.shape[0], bool)
        moments = {}
        for joint, comps in ca.MOMENT_COMPONENTS.items():
            moments[joint] = {}
            for c, comp in enumerate(comps):
                moments[joint][comp] = {}
                for s, side in enumerate(SIDES):
                    ok = [st for st in strides
                          if st.side == s and simulated[_window(st, fps, len(simulated))].all()]
                    moments[joint][comp][side] = _mean_sd(
                        [_cycle(m[joint][side][:, c], fps, st) for st in ok])
    grf = None
    if "grf" in a and mass is not None:
        vz = 100.0 * a["grf"][:, :, 2] / (mass * GRAVITY)
        grf = {side: _mean_sd([_cycle(vz[:, s], fps, st) for st in strides if st.side == s])
               for s, side in enumerate(SIDES)}
    return curves, moments, grf


def analyse(arrays: Mapping[str, Any], subject: SubjectSize | None = None) -> dict[str, Any]:
    """Gait analysis of a run (see the module doc); JSON-able.

    subject: height and mass (None or no mass: moments and GRF are not normalised and are left
    out). Top-level keys: speed_mps, cadence_spm,
    stride_length_m, … (both sides), left / right (per side, with sd), symmetry_index_pct,
    events, curves (angles), moments, grf_pct_bw, conventions, notes.
    """
    a = _check(arrays)
    fps = float(a["fps"].reshape(-1)[0])
    size = SubjectSize.given(subject)
    mass, height = size.mass_kg, size.height_m
    contact = clean_contact(a["contact"], fps)
    ev = detect_events(a["contact"], fps)
    strides = _strides(a, fps, ev, contact)
    sides = {side: _summary([st for st in strides if st.side == s])
             for s, side in enumerate(SIDES)}
    both = _summary(strides)
    curves, moments, grf = _curves(a, fps, strides, mass)
    notes: list[str] = []
    methods = {k: "strides" for k in SPATIOTEMPORAL if both[k] is not None}
    if not strides:
        from services.analysis.steps import short_walk

        values, per_side, methods = short_walk(a, fps, ev)
        both |= values
        for side in SIDES:
            sides[side] |= per_side[side]
        notes.append("no steady forward stride found (standing, turning, side or backward "
                     "stepping, or too short a walk)" + (
                         ": " + ", ".join(sorted(methods)) + " from the steps and the pelvis"
                         if methods else ""))
    if moments is None:
        notes.append("joint moments need simulated torques and the subject's mass")
    if "source" in a and (a["source"] > 0.5).any():
        rec = a["source"] > 0.5
        notes.append(f"the physics simulation fell and was recovered in "
                     f"{recovered_stretches(rec)} stretch(es): {100 * rec.mean():.0f} % of the "
                     "frames are the kinematic estimate (recovered), where neither the GRF nor "
                     "the joint torques are simulated")
    out: dict[str, Any] = {
        "subject": {"height_m": height, "mass_kg": mass},
        "fps": fps,
        "duration_s": round(a["root_pos"].shape[0] / fps, 3),
        "n_strides": {side: sides[side]["n_strides"] for side in SIDES},
        **{k: both[k] for k in SPATIOTEMPORAL},
        "left": sides["left"],
        "right": sides["right"],
        "symmetry_index_pct": _symmetry(sides["left"], sides["right"]),
        "methods": methods,
        "method_notes": {m: METHODS[m] for m in sorted(set(methods.values()))},
        "events": {side: {"initial_contact_s": [round(float(x), 4)
                                                for x in ev[side].initial_contact],
                          "toe_off_s": [round(float(x), 4) for x in ev[side].toe_off]}
                   for side in SIDES},
        "strides": [{"side": SIDES[st.side], "start_s": round(st.t0, 4),
                     "end_s": round(st.t1, 4), "toe_off_s": round(st.toe_off, 4)}
                    for st in strides],
        "cycle_samples": CYCLE_SAMPLES,
        "curves": curves,
        "moments": moments,
        "grf_pct_bw": grf,
        "conventions": ca.CONVENTIONS,
        "notes": notes,
    }
    return out
