"""The activities a procedural programme is made of, and a random programme for training data.

Every activity starts and ends with both feet planted side by side, so any sequence of them is
a valid programme: a `Walk` always begins with gait initiation from standing and ends with
gait termination (a closing step) back to standing.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

import numpy as np

from services.motion.gait_params import (
    PATHOLOGIES,
    GaitParams,
    Pathology,
    Subject,
    natural_cadence,
    within,
)


@dataclass(frozen=True)
class Stand:
    """Quiet standing for `duration` s, optionally shifting the weight from foot to foot."""

    duration: float = 2.0
    weight_shift: bool = False
    shift_period: float = 3.0  # s for a full left-right-left cycle
    sway_m: float = 0.004  # postural sway amplitude

    def __post_init__(self) -> None:
        within("Stand.duration", self.duration, 0.1, 3600.0, "0.1–3600 s")
        within("Stand.shift_period", self.shift_period, 1.0, 20.0, "1–20 s")
        within("Stand.sway_m", self.sway_m, 0.0, 0.03, "0–0.03 m")


@dataclass(frozen=True)
class Walk:
    """Walk `steps` steps (first step and closing step included) with gait `gait`, turning by
    `turn_deg` (counter-clockwise positive, up to ±180°) spread over the middle steps."""

    steps: int = 8
    gait: GaitParams = field(default_factory=GaitParams)
    turn_deg: float = 0.0
    lead: int = 0  # foot that steps first: 0 left, 1 right

    def __post_init__(self) -> None:
        if not 2 <= self.steps <= 100000:
            raise ValueError(f"Walk.steps={self.steps} must be >= 2 (initiation + closing)")
        if abs(self.turn_deg) > 180.0:
            raise ValueError(f"Walk.turn_deg={self.turn_deg} beyond ±180°")
        if self.turn_deg and self.steps < 4:
            raise ValueError("Walk: a turn while walking needs at least 4 steps")
        if self.lead not in (0, 1):
            raise ValueError(f"Walk.lead={self.lead} must be 0 (left) or 1 (right)")


@dataclass(frozen=True)
class TurnInPlace:
    """Turn on the spot by `angle_deg` (counter-clockwise positive, up to ±180°) in small steps."""

    angle_deg: float = 90.0
    step_time: float = 0.65  # s per step (swing + double support)

    def __post_init__(self) -> None:
        if not 10.0 <= abs(self.angle_deg) <= 180.0:
            raise ValueError(f"TurnInPlace.angle_deg={self.angle_deg}: |angle| must be 10–180°")
        within("TurnInPlace.step_time", self.step_time, 0.4, 2.0, "0.4–2 s")


@dataclass(frozen=True)
class SideSteps:
    """`steps` sideways step-and-close cycles toward `direction` (+1 left, -1 right)."""

    steps: int = 3
    direction: int = 1
    step_length: float = 0.3  # lateral travel per cycle, m
    step_time: float = 0.7  # s per single step (swing + double support)

    def __post_init__(self) -> None:
        within("SideSteps.steps", self.steps, 1, 1000, "1–1000")
        if self.direction not in (1, -1):
            raise ValueError(f"SideSteps.direction={self.direction} must be +1 or -1")
        within("SideSteps.step_length", self.step_length, 0.1, 0.6, "0.1–0.6 m")
        within("SideSteps.step_time", self.step_time, 0.45, 2.0, "0.45–2 s")


@dataclass(frozen=True)
class BackwardSteps:
    """Walk backwards `steps` steps (closing step included) at `speed` m/s."""

    steps: int = 4
    speed: float = 0.5
    lead: int = 0

    def __post_init__(self) -> None:
        if not 2 <= self.steps <= 1000:
            raise ValueError(f"BackwardSteps.steps={self.steps} must be >= 2")
        within("BackwardSteps.speed", self.speed, 0.2, 1.0, "0.2–1.0 m/s")
        if self.lead not in (0, 1):
            raise ValueError(f"BackwardSteps.lead={self.lead} must be 0 or 1")


Activity = Stand | Walk | TurnInPlace | SideSteps | BackwardSteps


def draw_subject(rng: np.random.Generator) -> Subject:
    """A random adult: height 1.45–2.0 m, BMI 16–40 (mode ≈ 24), mass clipped to 40–130 kg."""
    height = float(rng.uniform(1.45, 2.0))
    bmi = float(np.clip(rng.lognormal(math.log(24.5), 0.17), 16.0, 40.0))
    mass = float(np.clip(bmi * height**2, 40.0, 130.0))
    return Subject(height_m=height, mass_kg=mass)


def draw_pathology(rng: np.random.Generator) -> Pathology | None:
    """No pathology with probability 0.65, else one of PATHOLOGIES at severity 0.3–1."""
    if rng.random() >= 0.35:
        return None
    kind = str(rng.choice(PATHOLOGIES))
    side: int | None = int(rng.integers(2))
    if kind in ("crouch", "shuffling") or (
        kind in ("stiff_knee", "reduced_arm_swing") and rng.random() < 0.3
    ):
        side = None
    return Pathology(kind, side, float(rng.uniform(0.3, 1.0)))


# Normative walking (adults, overground): cadence ≈ 100–125 steps/min at 1.0–1.5 m/s with a
# between-person spread of about ±8 % at a given speed (natural_cadence ± CADENCE_SD), step
# width 8–12 cm (sd ≈ 3.5 cm), foot progression angle ≈ 5–7° out (sd ≈ 5°), forward trunk lean
# a few degrees, the arm swing's extremes at or shortly after the opposite heel strike.
CADENCE_SD = 0.08
SLOW_GAITS = ("crouch", "stiff_knee", "antalgic", "shuffling")


def _draw_speed(rng: np.random.Generator, pathology: Pathology | None) -> float:
    """Comfortable walking (≈ 1.0–1.5 m/s) mostly, slow and fast walking the rest."""
    r = rng.random()
    if r < 0.6:
        speed = rng.normal(1.25, 0.2)
    elif r < 0.8:
        speed = rng.uniform(0.3, 1.0)
    else:
        speed = rng.uniform(1.0, 2.0)
    if pathology is not None and pathology.kind in SLOW_GAITS:
        speed = min(speed, 1.3) * (0.9 - 0.3 * pathology.severity * (pathology.kind == "shuffling"))
    return float(np.clip(speed, 0.3, 2.0))


def walkable_cadence(cadence: float, speed: float, subject: Subject) -> float:
    """cadence clipped to 40–180 steps/min and to steps of 0.1–1.0 × height/1.7 m."""
    k = subject.height_m / 1.7
    lo, hi = 60.0 * speed / (1.0 * k), 60.0 * speed / 0.1
    return float(np.clip(cadence, max(40.0, lo), min(180.0, hi)))


def draw_gait(
    rng: np.random.Generator, subject: Subject, pathology: Pathology | None
) -> GaitParams:
    """Random gait from normative distributions: speed 0.3–2.0 m/s (60 % near 1.25), cadence
    natural × lognormal(CADENCE_SD) (shuffling: +15 % per severity: short quick steps), step
    width 3–22 cm, toe-out −5–20°, arm swing ×0.2–1.8 lagging heel strike by −0.15–0.35 of a
    step, trunk lean −2–14°, foot pitch at initial contact ×0.85–1.5 and at toe-off ×0.9–1.4
    (gait-lab feet roll further than the template: ≈ 20–27° toes up, 60–65° heel up), peak
    swing knee flexion ×0.95–1.2, pelvis vertical excursion ×0.45–1 (the template's reach-bound
    excursion, 4.5–7.5 cm at 1.1 m/s, is above the normative 2.7–4.8 cm over 0.7–1.6 m/s of
    Orendurff et al. 2004; people differ, so the scale is drawn rather than fixed), and the
    swing's velocity peak moved by swing_lag −1–2 (the template's cubic swing decelerates from
    mid-swing on; gait-lab ankles keep accelerating later and stop more sharply), and the
    foot's descent in late swing brought forward by landing_lead 0–0.15 (the template's
    ankle comes down slowly over the whole last third of swing, ≈ 4 m/s² of deceleration;
    gait-lab ankles descend at 0.5–0.9 m/s, stop 8–15 m/s² hard about 0.1 s before contact
    and approach the floor slowly; 0.14 reproduces that, 0 is the template), and the foot's
    pitch rate at toe-off lift_rate 2.5–6 times its mean over the lift roll (the template's
    2.5 has the ankle at 0.8–1.0 m/s when the toes leave the floor at 1.1 m/s walking;
    gait-lab ankles are at ≈ 1.5 m/s, their heel rising later and faster), and the knee's lift
    of the swing foot peaking at lift_peak 0.15–1/3 of swing (the template's 1/3 has the ankle
    highest 0.34–0.40 into swing, gait-lab ankles 0.18–0.25)."""
    speed = _draw_speed(rng, pathology)
    ratio = float(np.clip(rng.lognormal(0.0, CADENCE_SD), 0.8, 1.25))
    if pathology is not None and pathology.kind == "shuffling":
        ratio *= 1.0 + 0.15 * pathology.severity
    cadence = walkable_cadence(natural_cadence(speed, subject.height_m) * ratio, speed, subject)
    return GaitParams(
        speed=speed,
        cadence=cadence,
        step_width=float(np.clip(rng.normal(0.10, 0.035), 0.03, 0.22)),
        toe_out_deg=float(np.clip(rng.normal(6.0, 5.0), -5.0, 20.0)),
        arm_swing=float(np.clip(rng.normal(1.0, 0.35), 0.2, 1.8)),
        arm_phase=float(rng.uniform(-0.15, 0.35)),
        trunk_lean_deg=float(np.clip(rng.normal(4.0, 3.0), -2.0, 14.0)),
        heel_strike_scale=float(rng.uniform(0.85, 1.5)),
        toe_off_scale=float(rng.uniform(0.9, 1.4)),
        knee_flexion_scale=float(rng.uniform(0.95, 1.2)),
        vertical_scale=float(rng.uniform(0.45, 1.0)),
        swing_lag=float(rng.uniform(-1.0, 2.0)),
        landing_lead=float(rng.uniform(0.0, 0.15)),
        lift_rate=float(rng.uniform(2.5, 6.0)),
        lift_peak=float(rng.uniform(0.15, 1.0 / 3.0)),
        pathology=pathology,
    )


def _walk_gait(rng: np.random.Generator, base: GaitParams, subject: Subject) -> GaitParams:
    """base with the speed varied by ±20 % and the same cadence ratio to natural."""
    ratio = (base.cadence or natural_cadence(base.speed, subject.height_m)) / natural_cadence(
        base.speed, subject.height_m
    )
    speed = float(np.clip(base.speed * rng.uniform(0.8, 1.2), 0.3, 2.0))
    cadence = walkable_cadence(natural_cadence(speed, subject.height_m) * ratio, speed, subject)
    return replace(base, speed=speed, cadence=cadence)


def estimate_duration(act: Activity, subject: Subject) -> float:
    """Rough duration (s) of an activity, for filling a programme."""
    if isinstance(act, Stand):
        return act.duration
    if isinstance(act, Walk):
        step = 60.0 / (act.gait.cadence or natural_cadence(act.gait.speed, subject.height_m))
        return 1.0 + act.steps * step
    if isinstance(act, TurnInPlace):
        return 0.6 + (math.ceil(abs(act.angle_deg) / 40.0) + 1) * act.step_time
    if isinstance(act, SideSteps):
        return 0.6 + 2 * act.steps * act.step_time
    step = 60.0 / natural_cadence(act.speed, subject.height_m)
    return 1.0 + act.steps * step


def random_programme(rng: np.random.Generator, subject: Subject, seconds: float) -> list[Activity]:
    """A random programme at least `seconds` long: standing first, then walks (straight, with
    turns up to 180°), turns on the spot, side steps, backward steps and standing (with or
    without weight shifting). One gait style (and possibly one pathology) per programme."""
    pathology = draw_pathology(rng)
    base = draw_gait(rng, subject, pathology)
    prog: list[Activity] = [Stand(duration=float(rng.uniform(0.5, 2.0)))]
    total = 0.3 + prog[0].duration
    while total < seconds + 1.0:
        r = rng.random()
        act: Activity
        if r < 0.5:
            act = Walk(
                int(rng.integers(4, 21)), _walk_gait(rng, base, subject), lead=int(rng.integers(2))
            )
        elif r < 0.6:
            turn = float(rng.uniform(45.0, 180.0) * rng.choice([-1.0, 1.0]))
            steps = max(math.ceil(abs(turn) / 45.0) + 3, int(rng.integers(6, 13)))
            act = Walk(
                steps, _walk_gait(rng, base, subject), turn_deg=turn, lead=int(rng.integers(2))
            )
        elif r < 0.68:
            act = TurnInPlace(
                float(rng.uniform(30.0, 180.0) * rng.choice([-1.0, 1.0])),
                step_time=float(rng.uniform(0.55, 0.9)),
            )
        elif r < 0.78:
            act = SideSteps(
                int(rng.integers(1, 4)),
                int(rng.choice([-1, 1])),
                step_length=float(rng.uniform(0.2, 0.4)),
                step_time=float(rng.uniform(0.6, 0.95)),
            )
        elif r < 0.86:
            act = BackwardSteps(
                int(rng.integers(3, 7)),
                speed=float(rng.uniform(0.3, 0.7)),
                lead=int(rng.integers(2)),
            )
        else:
            act = Stand(
                duration=float(rng.uniform(1.0, 4.0)),
                weight_shift=bool(rng.random() < 0.5),
                shift_period=float(rng.uniform(1.5, 3.5)),
            )
        prog.append(act)
        total += estimate_duration(act, subject)
    return prog
