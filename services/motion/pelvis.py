"""The pelvis trajectory: a smoothed path between the feet, and a height the legs can reach.

Horizontal position and heading come from the plan's support keys (over the stance foot at mid
single support, between the feet when standing), Hann-smoothed into a continuous sway. The
orientation adds the keyed transverse rotation, obliquity and tilt. The height is the nominal
(keyed) height, but never more than both legs can reach with the knees a few degrees short of
straight: that bound is eroded and the result smoothed with the same reach, so the smooth
height stays under the bound (see signals.py) and leg IK always meets the planted feet.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from services.body import rotations as rot
from services.motion.foot_motion import FootTrack
from services.motion.footsteps import CHANNELS, Plan
from services.motion.leg_ik import LegGeometry
from services.motion.signals import erode, keyed, smooth

SMOOTHING_S = {
    "xy": 0.2,
    "heading": 0.25,
    "rot": 0.15,
    "roll": 0.15,
    "tilt": 0.15,
    "height": 0.1,
    "lean": 0.3,
    "side_lean": 0.2,
    "arm_l": 0.15,
    "arm_r": 0.15,
}
HEIGHT_SMOOTHING_S = 0.1
ENVELOPE_S = 0.35  # the lower envelope's reach: more than half a step at ≥ 86 steps/min
SCALE_SMOOTHING_S = 0.3  # the vertical scale blends over this between activities
REACH_MARGIN = np.radians(12.0)  # knees stay this far from fully straight


@dataclass
class PelvisTrack:
    """pos (N, 3), quat (N, 4) of the pelvis; heading (N,) its smoothed path heading (rad,
    without the gait rotation); channels: the smoothed keyed channels (N,) by name."""

    pos: np.ndarray
    quat: np.ndarray
    heading: np.ndarray
    channels: dict[str, np.ndarray]


def _about(axis: int, angle: np.ndarray) -> np.ndarray:
    aa = np.zeros((*angle.shape, 3))
    aa[..., axis] = angle
    return rot.axis_angle_to_quat(aa)


Anchors = tuple[np.ndarray, np.ndarray, np.ndarray]  # times (n,), ankles (n, 3), knees (n,)


def pelvis_track(
    plan: Plan,
    t: np.ndarray,
    fps: float,
    feet: tuple[FootTrack, FootTrack],
    legs: tuple[LegGeometry, LegGeometry],
    anchors: tuple[Anchors, Anchors] | None = None,
    xy_offset: np.ndarray | None = None,
) -> PelvisTrack:
    """The pelvis at times t, for the planned support keys and the feet's (base) tracks.

    anchors (per side, optional): instants at which that leg must reach an ankle position with
    the knee bent by a given angle (the trailing leg at toe-off), lowering the pelvis there.
    xy_offset (N, 2), optional: added to the keyed horizontal path (the dynamics correction)."""
    xy = smooth(keyed(plan.support_t, plan.support[:, :2], t), fps, SMOOTHING_S["xy"])
    if xy_offset is not None:
        xy = xy + xy_offset
    heading = smooth(keyed(plan.support_t, plan.support[:, 2], t), fps, SMOOTHING_S["heading"])
    ch = {c: smooth(keyed(*plan.channels[c], t), fps, SMOOTHING_S[c]) for c in CHANNELS}
    quat = rot.quat_mul(
        rot.quat_mul(rot.quat_about_z(heading + ch["rot"]), _about(0, ch["roll"])),
        _about(1, ch["tilt"]),
    )
    limit = np.full(t.shape, np.inf)
    for side in (0, 1):
        leg = legs[side]
        reach = float(leg.length(leg.straight + REACH_MARGIN))
        hip = rot.quat_apply(quat, np.broadcast_to(leg.hip, (*t.shape, 3)))
        ankle = feet[side].pos
        dh2 = ((xy + hip[:, :2] - ankle[:, :2]) ** 2).sum(-1)
        z = ankle[:, 2] + np.sqrt(np.maximum(reach**2 - dh2, 0.01 * reach**2)) - hip[:, 2]
        limit = np.minimum(limit, z)
        if anchors is not None and anchors[side][0].size:
            when, at, knee = anchors[side]
            f = np.clip(np.rint(when * fps).astype(int), 0, t.shape[0] - 1)
            length = leg.length(knee)
            d2 = ((xy[f] + hip[f, :2] - at[:, :2]) ** 2).sum(-1)
            z_at = at[:, 2] + np.sqrt(np.maximum(length**2 - d2, 0.01 * length**2)) - hip[f, 2]
            np.minimum.at(limit, f, z_at)
    z = smooth(
        np.minimum(ch["height"], erode(limit, fps, HEIGHT_SMOOTHING_S)), fps, HEIGHT_SMOOTHING_S
    )
    pos = np.concatenate([xy, _scaled_excursion(z, plan, t, fps)[:, None]], axis=-1)
    return PelvisTrack(pos=pos, quat=quat, heading=heading, channels=ch)


def _scaled_excursion(z: np.ndarray, plan: Plan, t: np.ndarray, fps: float) -> np.ndarray:
    """z with each walk's vertical excursion above its lower envelope scaled by the walk's
    vertical_scale (1 outside walks); the envelope stays under z, so the result does too."""
    scale = np.ones(t.shape)
    for seg in plan.segments:
        if "vertical_scale" in seg.info:
            scale[(t >= seg.t0) & (t < seg.t1)] = seg.info["vertical_scale"]
    if np.all(scale == 1.0):
        return z
    scale = np.minimum(smooth(scale, fps, SCALE_SMOOTHING_S), 1.0)
    low = smooth(erode(z, fps, ENVELOPE_S), fps, ENVELOPE_S)
    return low + scale * (z - low)
