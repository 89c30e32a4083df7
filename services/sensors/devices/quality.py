"""The calibration quality of a raw recording: which residuals need a look.

Each device's `meta.devices[name]["calibration"]` holds its residuals (see `calibrate`); a
residual past LIMITS adds a sentence to its `warnings`, saying what it is and what usually
causes it. The session is still calibrated: the figures are the clinician's to judge (the
dashboard shows them with the warnings), while a recording that cannot be calibrated at all
is refused.
"""

from __future__ import annotations

from typing import Any

LIMITS = {
    "gravity_axis_deg": 2.0,  # the accelerometer's vertical vs the filter's, still standing
    "heading_spread_deg": 10.0,  # stride directions (feet) / arm-swing axis (wrists)
    "body_weight_ratio_single_support": (0.8, 1.2),  # one insole's load, body weights
    "quiet_stance_share": (0.3, 0.7),  # one insole's share of the still standing
    "clock_spread_ms": 10.0,  # an insole's paired force events vs its foot IMU's impacts
}


def _over(q: dict[str, Any], key: str) -> float | None:
    """The residual `key` of `q` where it is past its limit (None: absent or within it)."""
    v = q.get(key)
    return v if v is not None and v > LIMITS[key] else None


def warnings(q: dict[str, Any]) -> list[str]:
    """The warnings of one device's calibration figures `q` (empty: nothing to look at)."""
    out = []
    if (g := _over(q, "gravity_axis_deg")) is not None:
        out.append(f"gravity axis {g:.1f}° off the filter's vertical while standing (over "
                   f"{LIMITS['gravity_axis_deg']:g}°): the device moved or slipped during the "
                   "still standing")
    if (h := _over(q, "heading_spread_deg")) is not None:
        out.append(f"heading spread {h:.1f}° (over {LIMITS['heading_spread_deg']:g}°): the "
                   "first walking stretch was not straight, or the device moved on the body")
    if "body_weight_ratio_single_support" in q:
        lo, hi = LIMITS["body_weight_ratio_single_support"]
        r = q["body_weight_ratio_single_support"]
        if r is None:
            out.append("no single support in the recording: the insole scale is unchecked")
        elif not lo <= r <= hi:
            out.append(f"{r:.2f} body weights in single support (expected {lo:g}–{hi:g}): "
                       "check the insole's cell map, pressure units and foot assignment")
    s = q.get("quiet_stance_share")
    if s is not None:
        lo, hi = LIMITS["quiet_stance_share"]
        if not lo <= s <= hi:
            out.append(f"carries {100 * s:.0f} % of the body weight in the still standing "
                       f"(expected {100 * lo:.0f}–{100 * hi:.0f} %): the subject leaned on "
                       "one foot, or the insoles read unevenly")
    if (c := _over(q, "clock_spread_ms")) is not None:
        out.append(f"its force events disagree with the foot IMU's impacts by {c:.1f} ms "
                   f"(over {LIMITS['clock_spread_ms']:g} ms): a stomp paired with the wrong "
                   "impact, or a drifting clock; check the time alignment")
    return out
