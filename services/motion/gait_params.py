"""Subjects and gait parameters of the procedural generator, and the gait cycle they imply.

`GaitParams` is what a caller asks for (speed, cadence or stride length, step width, arm swing,
trunk lean, an optional pathology); `resolve_gait` turns it, for one subject, into a `GaitCycle`
of concrete per-side timings, angles and amplitudes. Defaults follow normal adult gait: cadence
≈ 112 steps/min at 1.3 m/s (rising with speed), stance ≈ 62 % of the cycle, heel strike with
the foot ≈ 20° toe-up, toe-off with the foot ≈ 50° heel-up, peak swing knee flexion ≈ 60°,
pelvic rotation ≈ ±5°, pelvic list ≈ ±4°, shoulder swing ≈ ±18°, the arm at its extreme at
heel strike (arm_phase 0).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

PATHOLOGIES = (
    "stiff_knee", "antalgic", "crouch", "reduced_arm_swing", "trendelenburg", "shuffling",
)
# Pathologies that affect one side (None = both sides is allowed for these too, except antalgic
# and trendelenburg, which are asymmetric by nature).
_ONE_SIDED = ("antalgic", "trendelenburg")

TEMPLATE_HEIGHT = 1.70  # the subject height the default amplitudes refer to


def within(name: str, value: float, lo: float, hi: float, span: str) -> None:
    """Refuse a setting `name` whose value lies outside [lo, hi] (`span` says the range)."""
    if not lo <= value <= hi:
        raise ValueError(f"{name}={value} outside {span}")

@dataclass(frozen=True)
class Subject:
    """A person: standing height (m) and body mass (kg)."""

    height_m: float = 1.70
    mass_kg: float = 70.0

    def __post_init__(self) -> None:
        within("Subject.height_m", self.height_m, 1.0, 2.3, "1.0–2.3 m")
        within("Subject.mass_kg", self.mass_kg, 20.0, 250.0, "20–250 kg")

    @property
    def bmi(self) -> float:
        return self.mass_kg / self.height_m**2


@dataclass(frozen=True)
class Pathology:
    """A gait pathology: kind (one of PATHOLOGIES), side (0 left, 1 right, None both), severity."""

    kind: str
    side: int | None = None
    severity: float = 1.0

    def __post_init__(self) -> None:
        if self.kind not in PATHOLOGIES:
            raise ValueError(f"Pathology.kind={self.kind!r} is not one of {PATHOLOGIES}")
        if self.side not in (0, 1, None):
            raise ValueError(f"Pathology.side={self.side!r} must be 0 (left), 1 (right) or None")
        if self.kind in _ONE_SIDED and self.side is None:
            raise ValueError(f"Pathology {self.kind!r} needs a side (0 left, 1 right)")
        if not 0.0 < self.severity <= 1.0:
            raise ValueError(f"Pathology.severity={self.severity} must be in (0, 1]")

    def affects(self, side: int) -> bool:
        return self.side is None or self.side == side


@dataclass(frozen=True)
class GaitParams:
    """What a walk should look like. None means "natural for this speed and subject".

    speed m/s; cadence steps/min or stride_length m (two steps; give at most one of them);
    step_width m between the ankles' lines; toe_out_deg foot progression angle; arm_swing a
    scale on the natural shoulder swing (0 = none); arm_phase the lag of the arm swing's
    extremes after heel strike, fraction of a step (negative: ahead); trunk_lean_deg forward
    lean of the trunk; heel_strike_scale, toe_off_scale scale the foot's pitch at initial
    contact and at toe-off (people differ in how far they roll over the foot);
    knee_flexion_scale the peak swing knee flexion (and with it the foot's lift);
    vertical_scale the pelvis's vertical excursion over the gait cycle (1: as far as the legs'
    reach lets it drop in double support; lower: the mid-stance peaks come down, the stance
    knee bends more); swing_lag when in swing the foot moves fastest (0: the template's
    cubic; > 0 later, with a sharper deceleration before touch-down; < 0 earlier);
    landing_lead how much earlier in swing the foot comes down towards the floor (0: the
    template's; up to 0.15: a faster descent and a sharp stop before a slow last approach);
    lift_rate the foot's pitch rate at toe-off in units of its mean over the lift roll (2.5:
    the template's; up to 6: the heel rises late and fast, the ankle swinging forward before
    the toes leave the floor); lift_peak the fraction of swing at which the knee's lift of the
    foot peaks (1/3: the template's; down to 0.15: the foot highest just after toe-off).
    """

    speed: float = 1.3
    cadence: float | None = None
    stride_length: float | None = None
    step_width: float = 0.11
    toe_out_deg: float = 6.0
    arm_swing: float = 1.0
    arm_phase: float = 0.0
    trunk_lean_deg: float | None = None
    stance_fraction: float | None = None
    heel_strike_scale: float = 1.0
    toe_off_scale: float = 1.0
    knee_flexion_scale: float = 1.0
    vertical_scale: float = 1.0
    swing_lag: float = 0.0
    landing_lead: float = 0.0
    lift_rate: float = 2.5
    lift_peak: float = 1.0 / 3.0
    pathology: Pathology | None = None

    def __post_init__(self) -> None:
        within("GaitParams.speed", self.speed, 0.2, 2.5, "0.2–2.5 m/s")
        if self.cadence is not None and self.stride_length is not None:
            raise ValueError("GaitParams: give cadence or stride_length, not both")
        if self.cadence is not None and not 40.0 <= self.cadence <= 180.0:
            raise ValueError(f"GaitParams.cadence={self.cadence} outside 40–180 steps/min")
        if self.stride_length is not None and not 0.2 <= self.stride_length <= 2.2:
            raise ValueError(f"GaitParams.stride_length={self.stride_length} outside 0.2–2.2 m")
        within("GaitParams.step_width", self.step_width, 0.0, 0.4, "0–0.4 m")
        within("GaitParams.toe_out_deg", self.toe_out_deg, -10.0, 25.0, "-10–25°")
        within("GaitParams.arm_swing", self.arm_swing, 0.0, 2.0, "0–2")
        within("GaitParams.arm_phase", self.arm_phase, -0.4, 0.6, "-0.4–0.6 steps")
        if self.trunk_lean_deg is not None and not -10.0 <= self.trunk_lean_deg <= 40.0:
            raise ValueError(f"GaitParams.trunk_lean_deg={self.trunk_lean_deg} outside -10–40°")
        for name in ("heel_strike_scale", "toe_off_scale", "knee_flexion_scale"):
            if not 0.5 <= getattr(self, name) <= 2.0:
                raise ValueError(f"GaitParams.{name}={getattr(self, name)} outside 0.5–2")
        within("GaitParams.vertical_scale", self.vertical_scale, 0.2, 1.0, "0.2–1")
        within("GaitParams.swing_lag", self.swing_lag, -3.0, 3.0, "−3–3")
        within("GaitParams.landing_lead", self.landing_lead, 0.0, 0.15, "0–0.15")
        within("GaitParams.lift_rate", self.lift_rate, 2.5, 6.0, "2.5–6")
        within("GaitParams.lift_peak", self.lift_peak, 0.15, 0.5, "0.15–0.5")
        if self.stance_fraction is not None and not 0.52 <= self.stance_fraction <= 0.8:
            raise ValueError(f"GaitParams.stance_fraction={self.stance_fraction} outside 0.52–0.80")


def natural_cadence(speed: float, height_m: float) -> float:
    """Preferred cadence (steps/min) at a walking speed, for a subject's height."""
    return 112.0 * (speed / 1.3) ** 0.45 * math.sqrt(TEMPLATE_HEIGHT / height_m)


@dataclass(frozen=True)
class GaitCycle:
    """Concrete timings and amplitudes of one walk (angles in radians, per side [left, right])."""

    speed: float
    step_time: float  # mean time between consecutive heel strikes, s
    step_length: float  # mean distance between consecutive foot placements along the path, m
    double_support: float  # s, after each heel strike
    step_time_after: tuple[float, float]  # time from a heel strike of this side to the next one
    step_width: float
    toe_out: float
    heel_strike_pitch: tuple[float, float]  # foot pitch at initial contact (< 0: toes up)
    toe_off_pitch: tuple[float, float]  # foot pitch at toe-off (> 0: heel up)
    foot_flat_frac: float  # fraction of stance rolling over the heel
    heel_off_frac: float  # fraction of stance rolling over the toes (from heel-off)
    knee_peak: tuple[float, float]  # peak swing knee flexion
    knee_toe_off: tuple[float, float]  # knee flexion at toe-off (the heel rises as needed)
    knee_stance: float  # knee flexion at mid-stance (sets the pelvis height)
    clearance: float  # minimum toe clearance target in swing, m
    bow: tuple[float, float]  # outward bow of the swing path (circumduction), m
    sway_frac: float  # pelvis lateral shift toward the stance foot, fraction of half-width
    bob: float  # nominal pelvis drop in double support below mid-stance, m
    vertical_scale: float  # scale on the pelvis's vertical excursion (GaitParams)
    swing_lag: float  # the swing's horizontal progress warp (foot_motion.swing_progress)
    landing_lead: float  # the swing's vertical progress warp (foot_motion.landing_progress)
    lift_rate: float  # the toe-off pitch rate (foot_motion._lift_profile)
    lift_peak: float  # when in swing the knee's lift peaks (foot_motion.lift_bump)
    pelvis_rotation: float  # transverse rotation amplitude
    pelvis_list: tuple[float, float]  # swing-side drop during single support on this side
    hip_hike: tuple[float, float]  # swing-side raise while this side swings (stiff knee)
    arm_amplitude: tuple[float, float]  # shoulder flexion swing amplitude
    arm_lag: float  # s from a heel strike to the arm swing's extreme
    elbow_base: float
    trunk_lean: float
    trunk_side_lean: tuple[float, float]  # lean toward this side during its stance
    labels: tuple[str, ...] = field(default=())


def _deg(x: float) -> float:
    return math.radians(x)


def _step(p: GaitParams, subject: Subject) -> tuple[float, float]:
    """Step time (s) and length (m): the cadence given, from the stride length, or natural;
    a step the subject cannot walk is an error."""
    v = p.speed
    if p.cadence is not None:
        cadence = p.cadence
    elif p.stride_length is not None:
        cadence = 120.0 * v / p.stride_length
    else:
        cadence = natural_cadence(v, subject.height_m)
    step_time = 60.0 / cadence
    step_length = v * step_time
    if step_length > 1.1 * subject.height_m / TEMPLATE_HEIGHT or step_length < 0.08:
        raise ValueError(
            f"GaitParams give a step length of {step_length:.2f} m "
            f"(speed {v} m/s at {cadence:.0f} steps/min), not walkable by a "
            f"{subject.height_m:.2f} m subject"
        )
    return step_time, step_length


def resolve_gait(p: GaitParams, subject: Subject) -> GaitCycle:
    """The gait cycle of GaitParams p walked by subject."""
    v = p.speed
    k = subject.height_m / TEMPLATE_HEIGHT
    step_time, step_length = _step(p, subject)
    stance = p.stance_fraction or min(0.72, max(0.56, 0.615 - 0.055 * (v - 1.3)))
    hs = _deg(min(35.0, min(28.0, 8.0 + 10.0 * v) * p.heel_strike_scale))
    to = _deg(min(75.0, min(60.0, 25.0 + 22.0 * v) * p.toe_off_scale))
    knee_peak = _deg(min(80.0, (48.0 + 10.0 * v) * p.knee_flexion_scale))
    knee_to = _deg(20.0 + 8.0 * v)
    knee_stance = _deg(3.0 + 4.0 * v)
    arm = _deg((5.0 + 10.0 * v) * p.arm_swing)
    lean = _deg(p.trunk_lean_deg if p.trunk_lean_deg is not None else 2.0 + 2.0 * v)
    path = p.pathology
    per = {
        "hs": [hs, hs],
        "to": [to, to],
        "knee": [knee_peak, knee_peak],
        "bow": [0.01, 0.01],
        "knee_to": [knee_to, knee_to],
        "list": [_deg(1.5 + 2.0 * v)] * 2,
        "hike": [0.0, 0.0],
        "arm": [arm, arm],
        "side_lean": [0.0, 0.0],
        "after": [step_time, step_time],
    }
    clearance = 0.018 * k
    labels: tuple[str, ...] = ()
    if path is not None:
        labels = (f"pathology:{path.kind}",)
        for side in (0, 1):
            if path.affects(side):
                _one_side(per, path.kind, side, path.severity, k)
        if path.kind == "shuffling":
            clearance *= 1.0 - 0.6 * path.severity
            knee_stance += _deg(8.0 * path.severity)
            lean += _deg(8.0 * path.severity)
        if path.kind == "crouch":
            knee_stance = _deg(15.0 + 30.0 * path.severity)
            lean += _deg(10.0 * path.severity)
    ds = (2.0 * stance - 1.0) * step_time
    return GaitCycle(
        speed=v,
        step_time=step_time,
        step_length=step_length,
        double_support=ds,
        step_time_after=(per["after"][0], per["after"][1]),
        step_width=p.step_width,
        toe_out=_deg(p.toe_out_deg),
        heel_strike_pitch=(-per["hs"][0], -per["hs"][1]),
        toe_off_pitch=(per["to"][0], per["to"][1]),
        foot_flat_frac=0.14,
        heel_off_frac=0.35 + 0.08 * v,
        knee_peak=(per["knee"][0], per["knee"][1]),
        knee_toe_off=(per["knee_to"][0], per["knee_to"][1]),
        knee_stance=knee_stance,
        clearance=clearance,
        bow=(per["bow"][0], per["bow"][1]),
        sway_frac=max(0.25, 0.55 - 0.12 * v),
        bob=(0.018 + 0.012 * v) * k,
        vertical_scale=p.vertical_scale,
        swing_lag=p.swing_lag,
        landing_lead=p.landing_lead,
        lift_rate=p.lift_rate,
        lift_peak=p.lift_peak,
        pelvis_rotation=_deg(1.5 + 2.7 * v),
        pelvis_list=(per["list"][0], per["list"][1]),
        hip_hike=(per["hike"][0], per["hike"][1]),
        arm_amplitude=(per["arm"][0], per["arm"][1]),
        arm_lag=p.arm_phase * step_time,
        elbow_base=_deg(12.0 + 6.0 * v),
        trunk_lean=lean,
        trunk_side_lean=(per["side_lean"][0], per["side_lean"][1]),
        labels=labels,
    )


def _one_side(per: dict[str, list[float]], kind: str, side: int, s: float, k: float) -> None:
    """Apply pathology `kind` at severity s to one side of the per-side values `per` in place
    (their values on that side still the normal ones); k: the subject's height scale."""
    knee_peak, to, hs = per["knee"][side], per["to"][side], per["hs"][side]
    knee_to, arm, step_time = per["knee_to"][side], per["arm"][side], per["after"][side]
    if kind == "stiff_knee":
        per["knee"][side] = knee_peak - s * (knee_peak - _deg(22.0))
        per["bow"][side] = (0.01 + 0.06 * s) * k
        per["hike"][side] = _deg(8.0 * s)
        per["to"][side] = to * (1.0 - 0.5 * s)
        per["knee_to"][side] = knee_to * (1.0 - 0.7 * s)
    elif kind == "antalgic":
        a = 0.15 * s
        per["after"][side] = step_time * (1.0 - a)
        per["after"][1 - side] = step_time * (1.0 + a)
        per["hs"][side] = hs * (1.0 - 0.6 * s)
        per["to"][side] = to * (1.0 - 0.4 * s)
        per["side_lean"][side] = _deg(4.0 * s)
    elif kind == "crouch":
        per["knee"][side] = knee_peak - _deg(10.0 * s)
        per["hs"][side] = hs * (1.0 - 0.7 * s)
        per["to"][side] = to * (1.0 - 0.3 * s)
    elif kind == "reduced_arm_swing":
        per["arm"][side] = arm * (1.0 - 0.85 * s)
    elif kind == "trendelenburg":
        per["list"][side] = _deg(5.0 + 7.0 * s)
        per["side_lean"][side] = _deg(5.0 * s)
    elif kind == "shuffling":  # parkinsonian: flat-footed, low, little arm swing
        per["hs"][side] = hs * (1.0 - 0.8 * s)
        per["to"][side] = to * (1.0 - 0.5 * s)
        per["knee"][side] = knee_peak - _deg(18.0 * s)
        per["knee_to"][side] = knee_to * (1.0 - 0.4 * s)
        per["arm"][side] = arm * (1.0 - 0.7 * s)
