"""The footstep planner's state (services.motion.footsteps.Planner): the two footprints, the
heading and the clock, and the primitives every activity writes with — stances lifted and
landed, pelvis support keys and channel keys, the timeline's segments and labels."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from services.body.skeleton import Skeleton
from services.motion.foot_motion import LIFT_PEAK, Q_LIFT, FootGeometry, foot_geometry
from services.motion.gait_params import Subject
from services.motion.leg_ik import LegGeometry, leg_geometry

CHANNELS = ("rot", "roll", "tilt", "height", "lean", "side_lean", "arm_l", "arm_r")
SIDE_SIGN = (1.0, -1.0)  # left foot is on the +y side of the heading
FAR = 1.0e6  # "forever" for the first and last stance
MAX_TURN_PER_STEP = math.radians(50.0)
# walking: the pelvis passes over the stance ankle this many step times before mid single
# support (about 22 % of the gait cycle), so at heel strike it is a little ahead of midway
SUPPORT_LEAD = 0.1
SETTLE = 0.35  # s from the last touch-down to quiet standing


def rad(deg: float) -> float:
    return math.radians(deg)


@dataclass
class _Stance:
    t_on: float
    x: float
    y: float
    yaw: float
    pitch_on: float = 0.0
    dur_on: float = 0.0
    t_off: float = FAR
    pitch_off: float = 0.0
    dur_off: float = 0.0
    knee_off: float = 0.0
    knee_peak: float = 0.0
    clearance: float = 0.0
    bow: float = 0.0
    swing_lag: float = 0.0
    landing_lead: float = 0.0
    lift_rate: float = Q_LIFT
    lift_peak: float = LIFT_PEAK


@dataclass
class Segment:
    """One activity's place in the timeline. For walks, `strikes` are the heel-strike times and
    `info` carries the resolved speed (m/s) and cadence (steps/min)."""

    kind: str
    t0: float
    t1: float
    strikes: list[float] = field(default_factory=list)
    info: dict[str, float] = field(default_factory=dict)
    labels: list[str] = field(default_factory=list)


class PlannerState:
    """What the planner keeps between activities, and how an activity adds to it."""

    def __init__(
        self,
        subject: Subject,
        heading: float = 0.0,
        start: tuple[float, float] = (0.0, 0.0),
        lead_in: float = 0.3,
    ) -> None:
        self.subject = subject
        self.skel = Skeleton(subject.height_m)
        self.k = subject.height_m / 1.70
        self.legs: tuple[LegGeometry, LegGeometry] = (
            leg_geometry(self.skel, 0),
            leg_geometry(self.skel, 1),
        )
        self.feet: tuple[FootGeometry, FootGeometry] = (
            foot_geometry(self.skel, 0),
            foot_geometry(self.skel, 1),
        )
        rest = self.skel.rest_positions
        self.stand_width = float(rest[7, 1] - rest[8, 1])
        self.stand_toe_out = rad(6.0)
        self.heading = heading
        self.t = 0.0
        self.stances: list[list[_Stance]] = [[], []]
        for side in (0, 1):
            x, y = self._beside(np.array(start), heading, side, self.stand_width)
            self.stances[side].append(
                _Stance(-FAR, x, y, heading + SIDE_SIGN[side] * self.stand_toe_out)
            )
        self.support: list[tuple[float, float, float, float]] = []
        self.keys: dict[str, list[tuple[float, float]]] = {c: [] for c in CHANNELS}
        self.labels: list[str] = []
        self._activity_labels: list[str] = []
        self.segments: list[Segment] = []
        self.lean = rad(3.0)
        self._standing_keys(0.0)
        self.t = lead_in  # a moment of standing before the first activity
        self._standing_keys(self.t)

    # ---- geometry helpers -------------------------------------------------------------------

    @staticmethod
    def _beside(center: np.ndarray, heading: float, side: int, width: float) -> tuple[float, float]:
        lat = SIDE_SIGN[side] * 0.5 * width
        return (
            float(center[0] - math.sin(heading) * lat),
            float(center[1] + math.cos(heading) * lat),
        )

    def _foot(self, side: int) -> _Stance:
        return self.stances[side][-1]

    def _foot_xy(self, side: int) -> np.ndarray:
        s = self._foot(side)
        return np.array([s.x, s.y])

    def _center(self) -> np.ndarray:
        return 0.5 * (self._foot_xy(0) + self._foot_xy(1))

    def pelvis_height(self, knee: float, half_width: float) -> float:
        """Pelvis height with both ankles flat, half_width from the midline, knees at `knee`."""
        z = []
        for side in (0, 1):
            leg = self.legs[side]
            lat = half_width - abs(leg.hip[1])
            d = float(leg.length(knee))
            z.append(self.feet[side].ankle_height + math.sqrt(d * d - lat * lat) - leg.hip[2])
        return float(np.mean(z))

    # ---- keys -------------------------------------------------------------------------------

    def _key(self, t: float, **values: float) -> None:
        for name, v in values.items():
            lst = self.keys[name]
            if lst and t < lst[-1][0] - 1e-9:
                raise RuntimeError(
                    f"planner key for {name!r} at {t:.3f} s before {lst[-1][0]:.3f} s"
                )
            if lst and abs(t - lst[-1][0]) < 1e-6:
                lst[-1] = (t, float(v))
            else:
                lst.append((t, float(v)))

    def _support_key(self, t: float, xy: np.ndarray, yaw: float) -> None:
        if self.support:
            last = self.support[-1][3]
            yaw = last + math.remainder(yaw - last, 2.0 * math.pi)
            if abs(t - self.support[-1][0]) < 1e-6:
                self.support[-1] = (t, float(xy[0]), float(xy[1]), yaw)
                return
            if t < self.support[-1][0]:
                raise RuntimeError(f"support key at {t:.3f} s out of order")
        self.support.append((t, float(xy[0]), float(xy[1]), yaw))

    def _standing_keys(
        self, t: float, shift: float = 0.0, offset: np.ndarray | None = None
    ) -> None:
        """Keys for standing at t; shift in [-1, 1] moves the pelvis toward the left (+) or
        right (−) foot, as a fraction of the way to it."""
        left, right = self._foot_xy(0), self._foot_xy(1)
        c = 0.5 * (left + right)
        xy = c + shift * 0.5 * (left - right) * 0.7
        if offset is not None:
            xy = xy + offset
        half = 0.5 * float(np.linalg.norm(left - right))
        self._support_key(t, xy, self.heading)
        self._key(
            t,
            rot=0.0,
            roll=rad(2.5) * shift,
            tilt=0.0,
            height=self.pelvis_height(rad(3.0), half),
            lean=self.lean,
            side_lean=0.0,
            arm_l=0.0,
            arm_r=0.0,
        )

    def _single_support_key(
        self,
        t: float,
        stance_side: int,
        swing_from: np.ndarray,
        swing_to: np.ndarray,
        heading: float,
        sway: float,
    ) -> None:
        f = self._foot_xy(stance_side)
        m = 0.5 * (f + 0.5 * (swing_from + swing_to))
        d = f - m
        fwd = np.array([math.cos(heading), math.sin(heading)])
        lat = np.array([-fwd[1], fwd[0]])
        self._support_key(t, m + (d @ fwd) * fwd + sway * (d @ lat) * lat, heading)

    # ---- stances ----------------------------------------------------------------------------

    def _lift(
        self, side: int, t: float, pitch: float = 0.0, dur: float = 0.0, knee: float = 0.0,
        rate: float = Q_LIFT,
    ) -> np.ndarray:
        s = self._foot(side)
        if t <= s.t_on:
            raise RuntimeError(f"lift-off at {t:.3f} s before touch-down at {s.t_on:.3f} s")
        # the rolls fit in the stance: each at most 45 % of it (a foot planted since before
        # this activity counts as planted from the activity's start)
        span = t - (s.t_on if s.t_on > -FAR else self.t)
        dur = min(dur, 0.45 * span) if pitch else 0.0
        s.dur_on = min(s.dur_on, 0.45 * span)
        s.t_off, s.pitch_off, s.dur_off, s.knee_off, s.lift_rate = t, pitch, dur, knee, rate
        return np.array([s.x, s.y])

    def _land(
        self,
        side: int,
        t: float,
        xy: np.ndarray,
        yaw: float,
        pitch: float,
        dur: float,
        knee_peak: float,
        clearance: float,
        bow: float = 0.0,
        swing_lag: float = 0.0,
        landing_lead: float = 0.0,
        lift_peak: float = LIFT_PEAK,
    ) -> None:
        prev = self._foot(side)
        if t <= prev.t_off:
            raise RuntimeError(f"touch-down at {t:.3f} s before lift-off at {prev.t_off:.3f} s")
        self.stances[side].append(
            _Stance(
                t,
                float(xy[0]),
                float(xy[1]),
                float(yaw),
                pitch,
                dur if pitch else 0.0,
                knee_peak=knee_peak,
                clearance=clearance,
                bow=bow,
                swing_lag=swing_lag,
                landing_lead=landing_lead,
                lift_peak=lift_peak,
            )
        )

    # ---- activities -------------------------------------------------------------------------

    def _label(self, *names: str) -> None:
        for n in names:
            if n not in self.labels:
                self.labels.append(n)
            if n not in self._activity_labels:
                self._activity_labels.append(n)

    def _segment(
        self,
        kind: str,
        t0: float,
        strikes: list[float] | None = None,
        info: dict[str, float] | None = None,
    ) -> None:
        self.segments.append(
            Segment(kind, t0, self.t, strikes or [], info or {}, list(self._activity_labels))
        )
