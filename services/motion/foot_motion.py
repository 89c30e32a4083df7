"""Foot trajectories from the footstep plan: planted stances with ankle rockers, smooth swings.

A stance keeps the foot's footprint fixed. In its first part the foot rolls about the heel
point (heel strike, foot pitched toes-up, lowering to flat) or, for a forefoot landing, about
the toe-base joint; in its last part it rolls about the toe-base (MTP) joint with the toe
segment flat on the floor (heel-off to toe-off), or about the heel. Because each roll is a
rotation about a point that stays put, the contact point does not slide.

A swing joins the lift-off state to the touch-down state with cubic Hermite curves that match
position and velocity at both ends (so the motion is C1 through every contact change), plus a
lift bump peaking early in swing (its size set later so the knee reaches its target flexion), a
clearance bump that keeps every sole point above the floor, and an optional outward bow.

Foot pitch θ is a rotation about the foot's lateral (y) axis: θ > 0 heel up / toes down,
θ < 0 toes up. The foot's global rotation is Rz(yaw) · Ry(θ); the toe joint's local rotation
is Ry(τ).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from services.body import rotations as rot
from services.body.skeleton import TOE_JOINTS, Skeleton, sole_points
from services.motion.leg_ik import quat_y
from services.motion.signals import smoothstep

_EPS_T = 1e-4  # s, for one-sided derivatives at contact changes
LIFT_PEAK = 1.0 / 3.0  # the template's lift bump s²(1−s)⁴ peaks a third into swing
LIFT_PEAK_MIN = 0.15  # the earliest lift peak (s²(1−s)^b, b = 2 (1 − p) / p ≤ 11.3)
_TOE_RETURN = 0.5  # fraction of swing over which the toes leave / reach their contact angle
_LEAD_NORM = 0.75**6 * 0.25**2  # the peak of s⁶(1−s)² (at s = 0.75)
LANDING_LEAD_MAX = 0.15  # landing_progress is monotonic below 0.1545
Q_LANDING = 1.0  # foot pitch rate at touch-down, in units of pitch_on / dur_on
Q_LIFT = 2.5  # the template's foot pitch rate at lift-off, in units of pitch_off / dur_off
LIFT_RATE_MAX = 6.0  # the steepest lift roll (all s⁶), same units
PUSH_OFF_MAX = np.radians(75.0)  # steepest toe-off foot pitch
PUSH_OFF_PLAN = np.radians(68.0)  # the pitch the pelvis height leaves room for


@dataclass(frozen=True)
class FootGeometry:
    """Sole points of one foot: heel, ball, toe joint in the ankle frame; toe tip in toe frame."""

    heel: np.ndarray
    ball: np.ndarray
    toe_joint: np.ndarray
    toe_tip: np.ndarray

    @property
    def ankle_height(self) -> float:
        """Height of the ankle joint above a flat sole."""
        return float(-self.heel[2])


def foot_geometry(skel: Skeleton, side: int) -> FootGeometry:
    """Foot geometry of side 0 (left) or 1 (right), from skeleton.sole_points."""
    sp = sole_points(skel, side)
    return FootGeometry(
        heel=sp["heel"],
        ball=sp["ball"],
        toe_joint=skel.offsets[TOE_JOINTS[side]].copy(),
        toe_tip=sp["toe"],
    )


@dataclass
class StanceTable:
    """The stances of one foot, in time order (arrays of length K).

    t_on / t_off: touch-down and lift-off times; x, y, yaw: the flat footprint (ankle over the
    floor); pitch_on / dur_on: the landing roll (from pitch_on to flat over dur_on s);
    pitch_off / dur_off / lift_rate: the lift roll (from flat to pitch_off over the last dur_off
    s, pitch rate at lift-off lift_rate · pitch_off / dur_off; None: Q_LIFT);
    knee_off: knee flexion wanted at lift-off (0: none; see `push_off_pitch`);
    knee_peak, clearance, bow, swing_lag, landing_lead, lift_peak: the swing that ends at this
    stance (swing_lag: see `swing_progress`; landing_lead: see `landing_progress`; lift_peak:
    the fraction of swing at which the knee lift peaks, see `lift_bump`)."""

    t_on: np.ndarray
    t_off: np.ndarray
    x: np.ndarray
    y: np.ndarray
    yaw: np.ndarray
    pitch_on: np.ndarray
    dur_on: np.ndarray
    pitch_off: np.ndarray
    dur_off: np.ndarray
    knee_off: np.ndarray
    knee_peak: np.ndarray
    clearance: np.ndarray
    bow: np.ndarray
    swing_lag: np.ndarray | None = None
    landing_lead: np.ndarray | None = None
    lift_rate: np.ndarray | None = None
    lift_peak: np.ndarray | None = None

    def __len__(self) -> int:
        return int(self.t_on.shape[0])


@dataclass
class FootTrack:
    """Per-frame state of one foot and the swings it makes.

    pos (N, 3) ankle joint; yaw, pitch, toe (N,) rad; contact (N,) bool; swing (N,) index of the
    swing a frame is in (-1 in stance); phase (N,) fraction of that swing. Per swing (J,):
    t0, t1 (lift-off, touch-down), knee_peak (rad), clearance (m), landing_lead (the vertical
    progress warp, `landing_progress`; None: none), lift_peak (`lift_bump`; None: LIFT_PEAK)."""

    pos: np.ndarray
    yaw: np.ndarray
    pitch: np.ndarray
    toe: np.ndarray
    contact: np.ndarray
    swing: np.ndarray
    phase: np.ndarray
    t0: np.ndarray
    t1: np.ndarray
    knee_peak: np.ndarray
    clearance: np.ndarray
    landing_lead: np.ndarray | None = None
    lift_peak: np.ndarray | None = None

    def vertical_phase(self, j: np.ndarray, s: np.ndarray) -> np.ndarray:
        """The vertical progress of swing j[i] at fraction s[i] (s itself without a lead)."""
        if self.landing_lead is None:
            return s
        return landing_progress(s, self.landing_lead[j])

    def quat(self) -> np.ndarray:
        """Global rotation of the ankle body, (N, 4)."""
        return rot.quat_mul(rot.quat_about_z(self.yaw), quat_y(self.pitch))

    def toe_quat(self) -> np.ndarray:
        """Local rotation of the toe joint, (N, 4)."""
        return quat_y(self.toe)


def _landing_profile(s: np.ndarray) -> np.ndarray:
    """1 → 0 over the landing roll: slope −Q_LANDING at touch-down, flat at foot-flat."""
    return (2 * s**3 - 3 * s**2 + 1) - Q_LANDING * (s**3 - 2 * s**2 + s)


def _lift_profile(s: np.ndarray, rate: np.ndarray | float = Q_LIFT) -> np.ndarray:
    """0 → 1 over the lift roll: flat at heel-off, slope `rate` (Q_LIFT–LIFT_RATE_MAX) at
    lift-off: the template's cubic blended with s⁶ (the heel rising later and faster, so the
    ankle is already swinging forward while the toes are still on the floor). Monotonic."""
    mix = (np.asarray(rate) - Q_LIFT) / (LIFT_RATE_MAX - Q_LIFT)
    cubic = (3 * s**2 - 2 * s**3) + Q_LIFT * (s**3 - s**2)
    return (1.0 - mix) * cubic + mix * s**6


def _stance_pose(
    geo: FootGeometry, tab: StanceTable, k: np.ndarray, t: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Ankle position (n, 3), pitch and toe angle (n,) of stance k[i] at time t[i]."""
    dur_on, dur_off = tab.dur_on[k], tab.dur_off[k]
    rate = Q_LIFT if tab.lift_rate is None else np.clip(tab.lift_rate[k], Q_LIFT, LIFT_RATE_MAX)
    u = t - tab.t_on[k]
    w = tab.t_off[k] - t
    s_on = np.clip(np.divide(u, dur_on, out=np.ones_like(u), where=dur_on > 0), 0.0, 1.0)
    s_off = np.clip(1.0 - np.divide(w, dur_off, out=np.ones_like(w), where=dur_off > 0), 0.0, 1.0)
    pitch = np.where(
        u < dur_on,
        tab.pitch_on[k] * _landing_profile(s_on),
        np.where(w < dur_off, tab.pitch_off[k] * _lift_profile(s_off, rate), 0.0),
    )
    pivot = np.where((pitch < 0)[:, None], geo.heel, geo.toe_joint)
    c, s = np.cos(pitch), np.sin(pitch)
    dx = pivot[:, 0] - (pivot[:, 0] * c + pivot[:, 2] * s)
    dz = pivot[:, 2] - (-pivot[:, 0] * s + pivot[:, 2] * c)
    cy, sy = np.cos(tab.yaw[k]), np.sin(tab.yaw[k])
    pos = np.stack([tab.x[k] + cy * dx, tab.y[k] + sy * dx, geo.ankle_height + dz], axis=-1)
    toe = np.where(pitch > 0, -pitch, 0.0)
    return pos, pitch, toe


def _hermite(
    s: np.ndarray, p0: np.ndarray, v0: np.ndarray, p1: np.ndarray, v1: np.ndarray, dur: np.ndarray
) -> np.ndarray:
    """Cubic Hermite curve at fractions s with end values p and end rates v (per second)."""
    s2, s3 = s * s, s * s * s
    h00, h10, h01, h11 = 2 * s3 - 3 * s2 + 1, s3 - 2 * s2 + s, 3 * s2 - 2 * s3, s3 - s2
    if p0.ndim > s.ndim:
        h00, h10, h01, h11 = (h[..., None] for h in (h00, h10, h01, h11))
        dur = dur[..., None]
    return h00 * p0 + h10 * dur * v0 + h01 * p1 + h11 * dur * v1


def lift_bump(s: np.ndarray, peak: np.ndarray | float = LIFT_PEAK) -> np.ndarray:
    """Swing lift profile s²(1−s)^b / its peak: 0 with zero slope at both ends, 1 at s = peak
    (b = 2 (1 − peak) / peak; the template's peak 1/3 gives b = 4)."""
    p = np.clip(peak, LIFT_PEAK_MIN, 0.5)
    b = 2.0 * (1.0 - p) / p
    return s * s * (1.0 - s) ** b / (p * p * (1.0 - p) ** b)


def swing_progress(s: np.ndarray, lag: np.ndarray) -> np.ndarray:
    """The horizontal progress parameter of a swing at fractions s: s − lag · s²(1−s)², the same
    ends and end rates as s (the lift-off and touch-down velocities are kept); lag > 0 moves the
    foot's forward velocity peak later in swing (a shorter, sharper deceleration before
    touch-down), lag < 0 earlier. Monotonic for |lag| < 5."""
    return s - lag * s * s * (1.0 - s) ** 2


def landing_progress(s: np.ndarray, lead: np.ndarray) -> np.ndarray:
    """The vertical progress parameter of a swing at fractions s: s + lead · s⁶(1−s)² / its
    peak (at s = 0.75), the same ends and end rates as s (lift-off and touch-down states
    kept); lead > 0 brings the foot down earlier in late swing: a faster descent, then a sharp
    deceleration to a slow last approach to the floor (terminal swing as gait-lab ankles show
    it). Early swing and the lift hardly change. Monotonic for 0 ≤ lead ≤ LANDING_LEAD_MAX."""
    return s + lead * s**6 * (1.0 - s) ** 2 / _LEAD_NORM


def _landing_inverse(v: np.ndarray, lead: np.ndarray) -> np.ndarray:
    """The fractions s (per lead) at which landing_progress(s, lead) = v (bisection)."""
    lo, hi = np.zeros_like(lead), np.ones_like(lead)
    for _ in range(40):
        mid = 0.5 * (lo + hi)
        below = landing_progress(mid, lead) < v
        lo, hi = np.where(below, mid, lo), np.where(below, hi, mid)
    return 0.5 * (lo + hi)


def clearance_bump(s: np.ndarray) -> np.ndarray:
    """Symmetric bump 16 s²(1−s)²: 0 with zero slope at both ends, 1 at mid-swing."""
    return 16.0 * s * s * (1.0 - s) ** 2


def base_track(geo: FootGeometry, tab: StanceTable, t: np.ndarray, side_sign: float) -> FootTrack:
    """The foot's motion at times t, swings without the knee lift (added by `add_lift`)."""
    K = len(tab)
    k = np.clip(np.searchsorted(tab.t_on, t, side="right") - 1, 0, K - 1)
    contact = t <= tab.t_off[k]
    pos, pitch, toe = _stance_pose(geo, tab, k, t)
    yaw = tab.yaw[k].copy()
    swing = np.where(contact, -1, k)
    phase = np.zeros_like(t)
    J = K - 1
    lead = None
    if tab.landing_lead is not None and np.any(tab.landing_lead):
        lead = np.clip(tab.landing_lead[1:], 0.0, LANDING_LEAD_MAX)
    t0, t1 = tab.t_off[:J], tab.t_on[1:]
    if J > 0 and (~contact).any():
        ks, kn = np.arange(J), np.arange(1, K)
        pa, tha, toa = _stance_pose(geo, tab, ks, t0 - _EPS_T)
        p0, th0, to0 = _stance_pose(geo, tab, ks, t0)
        p1, th1, to1 = _stance_pose(geo, tab, kn, t1)
        pb, thb, tob = _stance_pose(geo, tab, kn, t1 + _EPS_T)
        v0, w0, r0 = (p0 - pa) / _EPS_T, (th0 - tha) / _EPS_T, (to0 - toa) / _EPS_T
        v1, w1, r1 = (pb - p1) / _EPS_T, (thb - th1) / _EPS_T, (tob - to1) / _EPS_T
        yaw0 = tab.yaw[:J]
        yaw1 = yaw0 + np.angle(np.exp(1j * (tab.yaw[1:] - yaw0)))
        m = ~contact
        j = k[m]
        dur = t1[j] - t0[j]
        s = np.clip((t[m] - t0[j]) / dur, 0.0, 1.0)
        phase[m] = s
        pos[m] = _hermite(s, p0[j], v0[j], p1[j], v1[j], dur)
        if tab.swing_lag is not None and np.any(tab.swing_lag):
            u = swing_progress(s, tab.swing_lag[1:][j])
            pos[m, :2] = _hermite(u, p0[j], v0[j], p1[j], v1[j], dur)[:, :2]
        if lead is not None:
            v = landing_progress(s, lead[j])
            pos[m, 2] = _hermite(v, p0[j, 2], v0[j, 2], p1[j, 2], v1[j, 2], dur)
        pitch[m] = _hermite(s, th0[j], w0[j], th1[j], w1[j], dur)
        # toes: leave their lift-off angle over the first part of swing, take their
        # touch-down angle over the last part (each a Hermite with matched end rates)
        zero = np.zeros_like(dur)
        a = np.clip(s / _TOE_RETURN, 0.0, 1.0)
        b = np.clip((s - 1.0 + _TOE_RETURN) / _TOE_RETURN, 0.0, 1.0)
        part = dur * _TOE_RETURN
        toe[m] = _hermite(a, to0[j], r0[j], zero, zero, part) + _hermite(
            b, zero, zero, to1[j], r1[j], part
        )
        yaw[m] = yaw0[j] + smoothstep(s) * (yaw1[j] - yaw0[j])
        mid = 0.5 * (yaw0[j] + yaw1[j])
        bow = tab.bow[1:][j] * clearance_bump(s) * side_sign
        pos[m, 0] += -np.sin(mid) * bow
        pos[m, 1] += np.cos(mid) * bow
    return FootTrack(
        pos=pos,
        yaw=yaw,
        pitch=pitch,
        toe=toe,
        contact=contact,
        swing=swing,
        phase=phase,
        t0=t0,
        t1=t1,
        knee_peak=tab.knee_peak[1:].copy(),
        clearance=tab.clearance[1:].copy(),
        landing_lead=lead,
        lift_peak=None if tab.lift_peak is None else tab.lift_peak[1:].copy(),
    )


def sole_heights(
    geo: FootGeometry, z: np.ndarray, pitch: np.ndarray, toe: np.ndarray
) -> np.ndarray:
    """Heights (N, 4) of heel, ball, toe joint and toe tip for ankle height z and angles."""
    c, s = np.cos(pitch), np.sin(pitch)

    def up(p: np.ndarray, cc: np.ndarray, ss: np.ndarray) -> np.ndarray:
        return -p[0] * ss + p[2] * cc

    heel = z + up(geo.heel, c, s)
    ball = z + up(geo.ball, c, s)
    joint = z + up(geo.toe_joint, c, s)
    tip = joint + up(geo.toe_tip, np.cos(pitch + toe), np.sin(pitch + toe))
    return np.stack([heel, ball, joint, tip], axis=-1)


def add_lift(track: FootTrack, geo: FootGeometry, lift: np.ndarray) -> None:
    """Raise each swing j by lift[j] · lift_bump, then add the smallest clearance bump that keeps
    every sole point at or above clearance[j] · clearance_bump (in place)."""
    m = track.swing >= 0
    if not m.any():
        return
    j, s = track.swing[m], track.phase[m]
    v = track.vertical_phase(j, s)
    peak = LIFT_PEAK if track.lift_peak is None else track.lift_peak[j]
    z = track.pos[m, 2] + lift[j] * lift_bump(v, peak)
    low = sole_heights(geo, z, track.pitch[m], track.toe[m]).min(axis=-1)
    bump = clearance_bump(v)
    ok = bump > 1e-3
    need = np.zeros_like(lift)
    np.maximum.at(need, j[ok], (track.clearance[j[ok]] * bump[ok] - low[ok]) / bump[ok])
    track.pos[m, 2] = z + np.maximum(need, 0.0)[j] * bump


def lift_probe(track: FootTrack, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Times (J,) at which each swing's lift bump peaks, and the base ankle position there (J, 3)
    (interpolated between the frames at times t)."""
    peak = (np.full(track.t0.shape, LIFT_PEAK) if track.lift_peak is None
            else np.clip(track.lift_peak, LIFT_PEAK_MIN, 0.5))
    s_pk = peak if track.landing_lead is None else _landing_inverse(peak, track.landing_lead)
    t_pk = track.t0 + s_pk * (track.t1 - track.t0)
    pos = np.stack([np.interp(t_pk, t, track.pos[:, d]) for d in range(3)], axis=-1)
    return t_pk, pos


def _push_off_stances(tab: StanceTable) -> np.ndarray:
    """Stances ending in a toe roll that ask for a bent knee at lift-off."""
    return (tab.pitch_off > 0) & (tab.knee_off > 0) & (tab.t_off < 1e5)


def toe_roll_ankle(geo: FootGeometry, tab: StanceTable, sel: np.ndarray,
                   pitch: np.ndarray) -> np.ndarray:
    """Ankle positions (n, 3) of the selected stances' feet rolled about the toe-base joint
    to `pitch` (n,)."""
    cy, sy = np.cos(tab.yaw[sel]), np.sin(tab.yaw[sel])
    tj = geo.toe_joint
    c, s = np.cos(pitch), np.sin(pitch)
    dx = tj[0] - (tj[0] * c + tj[2] * s)
    dz = tj[2] - (-tj[0] * s + tj[2] * c)
    return np.stack([tab.x[sel] + cy * dx, tab.y[sel] + sy * dx,
                     geo.ankle_height + dz + 0 * cy], axis=-1)


def push_off_anchors(geo: FootGeometry, tab: StanceTable) -> tuple[np.ndarray, np.ndarray,
                                                                    np.ndarray]:
    """(t_off (n,), ankle (n, 3), knee_off (n,)) of the push-off stances, with the foot at
    PUSH_OFF_PLAN: where the trailing ankle will be at lift-off, for the pelvis height."""
    sel = _push_off_stances(tab)
    ankle = toe_roll_ankle(geo, tab, sel, np.full(int(sel.sum()), PUSH_OFF_PLAN))
    return tab.t_off[sel], ankle, tab.knee_off[sel]


def push_off_pitch(geo: FootGeometry, tab: StanceTable, hip_at_off: np.ndarray,
                   length_at_off: np.ndarray) -> np.ndarray:
    """Toe-off pitch per stance (K,) so that the hip–ankle distance at lift-off is at most
    length_at_off (K,): the heel rises as far as the trailing leg needs to keep its knee bent
    (up to PUSH_OFF_MAX). Only push-off stances change, and only upward; hip_at_off (K, 3) is
    the hip joint at each lift-off."""
    out = tab.pitch_off.copy()
    sel = _push_off_stances(tab)
    if not sel.any():
        return out
    hip, want = hip_at_off[sel], length_at_off[sel]

    def dist(theta: np.ndarray) -> np.ndarray:
        return np.linalg.norm(hip - toe_roll_ankle(geo, tab, sel, theta), axis=-1)

    lo = tab.pitch_off[sel].copy()
    hi = np.full(lo.shape, PUSH_OFF_MAX)
    need = dist(lo) > want
    for _ in range(30):
        mid = 0.5 * (lo + hi)
        far = dist(mid) > want
        lo = np.where(far, mid, lo)
        hi = np.where(far, hi, mid)
    out[sel] = np.where(need, hi, tab.pitch_off[sel])
    return out
