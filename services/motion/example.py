"""The example session's motion (`grip demo`): one subject walking straight, as in a gait-lab
trial, so that the dashboard's gait metrics have steady strides on both sides to show."""

from __future__ import annotations

import math

import numpy as np

from services.motion.activities import Stand, Walk, draw_gait, draw_subject, estimate_duration
from services.motion.clip import Motion
from services.motion.footsteps import plan_programme
from services.motion.procedural import synthesize


def straight_walk(seed: int, seconds: float, fps: float = 60.0) -> Motion:
    """A random healthy subject standing for a second, then walking straight at their own
    gait for the rest of `seconds` (at least 2 s), exactly round(seconds · fps) frames long.
    Deterministic in seed."""
    if not 2.0 <= seconds <= 600.0:
        raise ValueError(f"seconds={seconds} outside 2–600 s")
    rng = np.random.default_rng(seed)
    subject = draw_subject(rng)
    gait = draw_gait(rng, subject, None)
    stand = Stand(duration=1.0)
    step = (estimate_duration(Walk(steps=3, gait=gait), subject)
            - estimate_duration(Walk(steps=2, gait=gait), subject))
    steps = max(4, math.ceil((seconds - stand.duration) / step) + 2)
    programme = [stand, Walk(steps=steps, gait=gait), Stand(duration=2.0)]
    plan = plan_programme(programme, subject, float(rng.uniform(-math.pi, math.pi)), (0.0, 0.0))
    motion = synthesize(plan, fps, frames=int(round(seconds * fps)))
    motion.labels = ["stand", "walk"]
    return motion
