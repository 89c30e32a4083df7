"""Footstep planner: a programme of activities → stances of each foot + keyed body channels.

The planner walks through the programme keeping the two footprints, the body heading and the
clock. Each activity appends stances (touch-down/lift-off times, footprint, rocker angles) and
keys for the pelvis path (over the stance foot at mid single support, between the feet when
standing) and for the scalar channels the body is posed from:

  rot        pelvis transverse rotation (rad, + counter-clockwise), keyed at heel strikes
  roll       pelvis obliquity (rad, + left side up), keyed at mid single support
  tilt       pelvis anterior tilt (rad)
  height     nominal pelvis height (m), high at mid-stance, lower at heel strike
  lean       trunk forward lean (rad); side_lean: trunk lean toward +y (rad)
  arm_l/arm_r  shoulder flexion (rad, + forward), keyed at heel strikes (counter to the legs)

Times are seconds from the start of the programme; positions are metres in the world (z up).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from services.motion.activities import (
    Activity,
    BackwardSteps,
    SideSteps,
    Stand,
    TurnInPlace,
    Walk,
)
from services.motion.foot_motion import LIFT_PEAK, StanceTable
from services.motion.footstep_state import (
    CHANNELS,
    MAX_TURN_PER_STEP,
    SETTLE,
    SIDE_SIGN,
    SUPPORT_LEAD,
    PlannerState,
    Segment,
    rad,
)
from services.motion.gait_params import GaitCycle, GaitParams, Subject, resolve_gait

__all__ = ["CHANNELS", "SIDE_SIGN", "Plan", "Planner", "Segment", "plan_programme"]


@dataclass
class Plan:
    """The planned programme: per-foot stance tables, pelvis path keys, channel keys."""

    subject: Subject
    stances: tuple[StanceTable, StanceTable]
    support_t: np.ndarray
    support: np.ndarray  # (K, 3): x, y, heading yaw (unwrapped)
    channels: dict[str, tuple[np.ndarray, np.ndarray]]
    end_time: float
    labels: list[str]
    segments: list[Segment]


class Planner(PlannerState):
    """Builds a Plan activity by activity; see the module docstring."""

    def add(self, act: Activity) -> None:
        """Append one activity to the plan."""
        self._activity_labels = []
        if isinstance(act, Stand):
            self.stand(act)
        elif isinstance(act, Walk):
            self.walk(act)
        elif isinstance(act, TurnInPlace):
            self.turn_in_place(act)
        elif isinstance(act, SideSteps):
            self.side_steps(act)
        elif isinstance(act, BackwardSteps):
            self.backward(act)
        else:
            raise TypeError(f"unknown activity {act!r}")

    def stand(self, act: Stand) -> None:
        t0, t1 = self.t, self.t + act.duration
        self._label("stand")
        cycles = round(act.duration / act.shift_period) if act.weight_shift else 0
        if cycles:
            self._label("weight_shift")
        period = act.duration / cycles if cycles else act.shift_period
        n = max(1, int(math.ceil(act.duration / 0.25)))
        a = act.sway_m * self.k
        for i in range(n + 1):
            t = t0 + act.duration * i / n
            ph = t - t0
            sway = a * np.array(
                [
                    math.sin(1.3 * ph) + 0.5 * math.sin(3.1 * ph + 1.0),
                    math.sin(1.1 * ph + 2.0) + 0.4 * math.sin(2.7 * ph),
                ]
            )
            taper = min(1.0, ph / 0.5, (t1 - t) / 0.5)
            shift = math.sin(2.0 * math.pi * ph / period) if cycles else 0.0
            self._standing_keys(t, shift=shift, offset=sway * taper / 1.5)
        self.t = t1
        self._segment("stand", t0)

    def walk(self, act: Walk) -> None:
        g = resolve_gait(act.gait, self.subject)
        self._label("walk", "gait_initiation", "gait_termination", *g.labels)
        if act.turn_deg:
            self._label("turn_walking")
        self._walk(act.steps, g, rad(act.turn_deg), act.lead, backward=False, kind="walk")

    def backward(self, act: BackwardSteps) -> None:
        params = GaitParams(
            speed=act.speed, step_width=0.13 * self.k, arm_swing=0.4, trunk_lean_deg=1.0
        )
        g = resolve_gait(params, self.subject)
        self._label("backward_step")
        self._walk(act.steps, g, 0.0, act.lead, backward=True, kind="backward")

    def _walk(
        self, n: int, g: GaitCycle, turn: float, lead: int, backward: bool, kind: str
    ) -> None:
        t_start = self.t
        dirn = -1.0 if backward else 1.0
        dpsi, adv = _turn_per_step(n, turn), _advance_per_step(n)
        L, ds = g.step_length, g.double_support
        swing_time = g.step_time - ds
        z_ms = [self.pelvis_height(g.knee_stance, 0.5 * g.step_width) for _ in (0, 1)]
        center = self._center()
        psi = self.heading
        sides = [lead if i % 2 == 1 else 1 - lead for i in range(n + 1)]
        strikes: list[float] = []
        # gait initiation: the lead foot rolls onto its toes and lifts
        t_off = t_start + 0.3 + 0.3 * g.step_time
        hs_prev = t_start
        for i in range(1, n + 1):
            side, other = sides[i], 1 - sides[i]
            closing = i == n
            psi_new = psi + dpsi[i]
            mid_psi = psi + 0.5 * dpsi[i]
            slow = 1.0 - 0.45 * min(1.0, abs(dpsi[i]) / MAX_TURN_PER_STEP)
            center = center + dirn * adv[i] * L * slow * np.array(
                [math.cos(mid_psi), math.sin(mid_psi)]
            )
            width = self.stand_width if closing else g.step_width
            target = np.array(self._beside(center, psi_new, side, width))
            yaw = psi_new + SIDE_SIGN[side] * (self.stand_toe_out if closing else g.toe_out)
            stance_nom = g.step_time_after[side] + ds
            if i == 1:
                t_lift, swing = t_off, 1.1 * swing_time
            else:
                t_lift, swing = hs_prev + ds, g.step_time_after[other] - ds
            t_land = t_lift + swing
            pitch_off, dur_off, pitch_on, dur_on = _rockers(g, side, stance_nom, i == 1, closing,
                                                            backward)
            knee_off = 0.0 if backward else g.knee_toe_off[side] * (0.7 if i == 1 else 1.0)
            lift_from = self._lift(side, t_lift, pitch_off, dur_off, knee_off, g.lift_rate)
            knee = g.knee_peak[side] * (0.8 if backward or closing else 1.0)
            self._single_support_key(
                0.5 * (t_lift + t_land) - SUPPORT_LEAD * g.step_time,
                other,
                lift_from,
                target,
                mid_psi,
                g.sway_frac,
            )
            lean_side = SIDE_SIGN[other] * g.trunk_side_lean[other]
            roll = SIDE_SIGN[other] * g.pelvis_list[other] + SIDE_SIGN[side] * g.hip_hike[side]
            self._key(
                0.5 * (t_lift + t_land),
                roll=roll,
                height=z_ms[other],
                side_lean=lean_side,
                lean=g.trunk_lean,
                tilt=-rad(1.0),
            )
            self._land(
                side,
                t_land,
                target,
                yaw,
                pitch_on,
                dur_on,
                knee,
                g.clearance * (1.2 if backward else 1.0),
                g.bow[side],
                *_swing_shape(g, backward or closing),
            )
            strikes.append(t_land)
            amp = 0.0 if closing else (0.5 if i == 1 else 1.0)
            self._strike_keys(g, side, t_land, dirn * amp, closing, z_ms[side])
            hs_prev = t_land
            psi = psi_new
        self.heading = psi
        self.t = hs_prev + SETTLE
        self._standing_keys(self.t)
        info = {"speed": g.speed, "cadence": 60.0 / g.step_time, "step_length": g.step_length,
                "vertical_scale": g.vertical_scale}
        self._segment(kind, t_start, strikes, info)

    def _strike_keys(self, g: GaitCycle, side: int, t_land: float, amp: float, closing: bool,
                     z_ms: float) -> None:
        """The channel keys of a heel strike of `side` (amp: signed by the walking direction,
        0 for the closing step)."""
        other = 1 - side
        # the side that lands is forward: pelvis turned away from it, its arm back
        arm = {0: "arm_l", 1: "arm_r"}
        self._key(t_land, rot=-SIDE_SIGN[side] * amp * g.pelvis_rotation, tilt=rad(1.0))
        # the arms reach their extremes arm_lag after the strike (the closing step: at it)
        t_arm = max([t_land + (0.0 if closing else g.arm_lag)]
                    + [k[0] for k in self.keys[arm[side]][-1:]])
        self._key(t_arm, **{arm[side]: -amp * g.arm_amplitude[side],
                            arm[other]: amp * g.arm_amplitude[other]})
        # the pelvis is lowest in double support
        self._key(
            t_land if closing else t_land + 0.5 * g.double_support,
            height=z_ms if closing else z_ms - g.bob,
        )

    def turn_in_place(self, act: TurnInPlace) -> None:
        self._label("turn_in_place")
        t0 = self.t
        angle = rad(act.angle_deg)
        n = max(2, math.ceil(abs(angle) / rad(40.0)))
        delta = angle / n
        first = 0 if angle > 0 else 1
        center = self._center()
        swing = 0.6 * act.step_time
        ds = act.step_time - swing
        t = t0 + 0.25
        psi = self.heading
        for i in range(1, n + 2):
            side = first if i % 2 == 1 else 1 - first
            psi_new = psi + delta if i <= n else psi
            target = np.array(self._beside(center, psi_new, side, self.stand_width))
            yaw = psi_new + SIDE_SIGN[side] * self.stand_toe_out
            lift_from = self._lift(side, t)
            heading = 0.5 * (
                self._foot(1 - side).yaw - SIDE_SIGN[1 - side] * self.stand_toe_out + psi_new
            )
            self._single_support_key(t + 0.5 * swing, 1 - side, lift_from, target, heading, 0.3)
            self._key(
                t + 0.5 * swing,
                roll=SIDE_SIGN[1 - side] * rad(1.5),
                height=self.pelvis_height(rad(10.0), 0.5 * self.stand_width),
            )
            self._land(side, t + swing, target, yaw, 0.0, 0.0, rad(32.0), 0.015 * self.k)
            t += swing + ds
            psi = psi_new
        self.heading = psi
        self.t = t - ds + SETTLE
        self._standing_keys(self.t)
        self._segment("turn_in_place", t0)

    def side_steps(self, act: SideSteps) -> None:
        self._label("side_step")
        t0 = self.t
        lead = 0 if act.direction > 0 else 1
        lat = act.direction * np.array([-math.sin(self.heading), math.cos(self.heading)])
        swing = 0.6 * act.step_time
        ds = act.step_time - swing
        t = t0 + 0.25
        z = self.pelvis_height(rad(10.0), 0.5 * self.stand_width)
        for _ in range(act.steps):
            for side in (lead, 1 - lead):
                if side == lead:
                    target = self._foot_xy(side) + act.step_length * self.k * lat
                else:
                    target = self._foot_xy(lead) - self.stand_width * lat
                lift_from = self._lift(side, t)
                self._single_support_key(
                    t + 0.5 * swing, 1 - side, lift_from, target, self.heading, 0.45
                )
                self._key(t + 0.5 * swing, roll=SIDE_SIGN[1 - side] * rad(2.0), height=z)
                self._land(
                    side,
                    t + swing,
                    target,
                    self._foot(side).yaw,
                    0.0,
                    0.0,
                    rad(35.0),
                    0.02 * self.k,
                )
                t += swing + ds
        self.t = t - ds + SETTLE
        self._standing_keys(self.t)
        self._segment("side_steps", t0)

    # ---- result -----------------------------------------------------------------------------

    def finish(self, tail: float = 0.5) -> Plan:
        """Close the plan with `tail` s of standing and return it."""
        end = self.t + tail
        self._standing_keys(end)
        tables = []
        for side in (0, 1):
            st = self.stances[side]
            col = {
                f: np.array([getattr(s, f) for s in st], dtype=float)
                for f in (
                    "t_on",
                    "t_off",
                    "x",
                    "y",
                    "yaw",
                    "pitch_on",
                    "dur_on",
                    "pitch_off",
                    "dur_off",
                    "knee_off",
                    "knee_peak",
                    "clearance",
                    "bow",
                    "swing_lag",
                    "landing_lead",
                    "lift_rate",
                    "lift_peak",
                )
            }
            tables.append(StanceTable(**col))
        sup = np.array(self.support)
        channels = {
            c: (np.array([k[0] for k in v]), np.array([k[1] for k in v]))
            for c, v in self.keys.items()
        }
        return Plan(
            self.subject,
            (tables[0], tables[1]),
            sup[:, 0],
            sup[:, 1:],
            channels,
            end,
            list(self.labels),
            list(self.segments),
        )


def _swing_shape(g: GaitCycle, plain: bool) -> tuple[float, float, float]:
    """swing_lag, landing_lead, lift_peak of a step's swing (the template's when plain: the
    backward and closing steps)."""
    return (0.0, 0.0, LIFT_PEAK) if plain else (g.swing_lag, g.landing_lead, g.lift_peak)


def _rockers(g: GaitCycle, side: int, stance: float, first: bool, closing: bool,
             backward: bool) -> tuple[float, float, float, float]:
    """Toe-off pitch and duration, heel-strike pitch and duration (rad, s) of one step."""
    if backward:
        return -rad(8.0), 0.18 * stance, rad(12.0), 0.2 * stance
    return (g.toe_off_pitch[side] * (0.6 if first or closing else 1.0),
            g.heel_off_frac * stance,
            g.heel_strike_pitch[side] * (0.4 if closing else 1.0),
            g.foot_flat_frac * stance)


def _turn_per_step(n: int, turn: float) -> np.ndarray:
    """Heading change (rad) at each of the n + 1 foot placements of a walk: the turn spread
    over steps 1..n-1, half weight on the first and last."""
    w = np.ones(n + 1)
    w[0] = w[n] = 0.0
    w[1] = w[n - 1] = 0.5 if n > 3 else w[1]
    dpsi = turn * w / w.sum() if turn else np.zeros(n + 1)
    if np.abs(dpsi).max() > MAX_TURN_PER_STEP + 1e-9:
        raise ValueError(
            f"a {math.degrees(turn):.0f}° turn in {n} steps needs "
            f"{math.degrees(np.abs(dpsi).max()):.0f}° per step; at most "
            f"{math.degrees(MAX_TURN_PER_STEP):.0f}° — add steps"
        )
    return dpsi


def _advance_per_step(n: int) -> np.ndarray:
    """Fraction of the step length each placement advances: shorter first and last steps."""
    adv = np.ones(n + 1)
    adv[0], adv[1], adv[n] = 0.0, 0.6, 0.0
    if n >= 3:
        adv[n - 1] = 0.75
    if n >= 4:
        adv[2] = 0.9
    return adv


def plan_programme(
    programme: Sequence[Activity],
    subject: Subject,
    heading: float = 0.0,
    start: tuple[float, float] = (0.0, 0.0),
) -> Plan:
    """Plan a whole programme for subject, starting at `start` facing `heading` (rad)."""
    if not programme:
        raise ValueError("the programme has no activities")
    planner = Planner(subject, heading, start)
    for act in programme:
        planner.add(act)
    return planner.finish()
