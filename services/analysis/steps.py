"""Spatio-temporal values of a walk too short for a full stride (a lab trial over a few force
plates), from its steps: a step runs from one foot's initial contact (IC) to the other's next.

* walking speed: the pelvis's horizontal displacement from the walk's first to its last gait
  event (IC or toe off, either foot), over that time;
* cadence: steps per minute from the accepted steps' mean duration;
* step time: the accepted steps' mean duration (per side: the steps that end on that foot);
* step length / width: the ankle of the foot landing against the other ankle at the step's
  start, along / across the walk's direction (the pelvis's displacement over the whole walk,
  free of the side-to-side sway a single step's carries: a short lab walk is straight).
A step counts when it lasts MIN_STEP_S–MAX_STEP_S (half the stride limits) and the pelvis
moves at least MIN_STEP_M forward along its own heading (gait.MIN_FORWARD_FRACTION), as
strides do. Stride values (stride length / time, stance, swing, double and single support)
need a full stride and stay empty; gait.METHODS says how each value was obtained.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from services.analysis.events import SIDES, SideEvents
from services.analysis.gait import (
    MAX_STRIDE_S,
    MIN_FORWARD_FRACTION,
    MIN_STRIDE_M,
    MIN_STRIDE_S,
    _interp,
)
from services.body import rotations as rot
from services.body.skeleton import FOOT_JOINTS

MIN_STEP_S, MAX_STEP_S, MIN_STEP_M = MIN_STRIDE_S / 2, MAX_STRIDE_S / 2, MIN_STRIDE_M / 2


def _walk_span(ev: dict[str, SideEvents]) -> tuple[float, float] | None:
    """First and last gait event (IC or TO, either foot), s."""
    times = [float(t) for side in SIDES for t in (*ev[side].initial_contact, *ev[side].toe_off)]
    return (min(times), max(times)) if len(times) > 1 else None


def steps(a: dict[str, np.ndarray], fps: float, ev: dict[str, SideEvents]
          ) -> list[dict[str, float]]:
    """The accepted steps: side (of the landing foot), t0, t1, and their values."""
    root = a["root_pos"]
    span = _walk_span(ev)
    if span is None:
        return []
    walk = _interp(root, fps, span[1])[:2] - _interp(root, fps, span[0])[:2]
    if np.hypot(*walk) < MIN_STEP_M:
        return []
    u = walk / np.hypot(*walk)
    n = np.array([-u[1], u[0]])
    ankles = np.asarray(a["joint_pos"][:, list(FOOT_JOINTS)], dtype=np.float64)
    heading = np.unwrap(rot.heading_angle(a["joint_quat"][:, 0].astype(np.float64)))
    ics = sorted((float(t), s) for s, side in enumerate(SIDES)
                 for t in ev[side].initial_contact)
    out = []
    for (t0, s0), (t1, s1) in zip(ics[:-1], ics[1:], strict=True):
        if s0 == s1 or not MIN_STEP_S <= t1 - t0 <= MAX_STEP_S:
            continue
        disp = _interp(root, fps, t1)[:2] - _interp(root, fps, t0)[:2]
        dist = float(np.hypot(*disp))
        direction = math.atan2(disp[1], disp[0])
        hm = float(_interp(heading, fps, 0.5 * (t0 + t1)))
        if dist < MIN_STEP_M or math.cos(direction - hm) < MIN_FORWARD_FRACTION:
            continue
        vec = _interp(ankles[:, s1], fps, t1)[:2] - _interp(ankles[:, s0], fps, t0)[:2]
        out.append({"side": s1, "t0": t0, "t1": t1, "step_time_s": t1 - t0,
                    "cadence_spm": 60.0 / (t1 - t0), "step_length_m": float(vec @ u),
                    "step_width_m": float(abs(vec @ n))})
    return out


def _mean(values: list[float]) -> float | None:
    return round(float(np.mean(values)), 4) if values else None


def short_walk(a: dict[str, np.ndarray], fps: float, ev: dict[str, SideEvents]
               ) -> tuple[dict[str, Any], dict[str, dict[str, Any]], dict[str, str]]:
    """(values for both sides, per-side values, method per key) of a walk without a full
    stride; empty where there are no steps."""
    found = steps(a, fps, ev)
    both: dict[str, Any] = {}
    sides: dict[str, dict[str, Any]] = {side: {} for side in SIDES}
    methods: dict[str, str] = {}
    span = _walk_span(ev)
    if span is not None:
        d = _interp(a["root_pos"], fps, span[1])[:2] - _interp(a["root_pos"], fps, span[0])[:2]
        if np.hypot(*d) >= MIN_STEP_M:
            both["speed_mps"] = round(float(np.hypot(*d)) / (span[1] - span[0]), 4)
            methods["speed_mps"] = "pelvis"
    if not found:
        return both, sides, methods
    for k in ("step_time_s", "step_length_m", "step_width_m"):
        both[k] = _mean([st[k] for st in found])
        for s, side in enumerate(SIDES):
            sides[side][k] = _mean([st[k] for st in found if st["side"] == s])
        methods[k] = "steps"
    both["cadence_spm"] = round(60.0 / float(np.mean([st["step_time_s"] for st in found])), 4)
    methods["cadence_spm"] = "steps"
    return both, sides, methods
