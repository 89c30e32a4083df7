"""A walk's vertical_scale (the pelvis excursion shrinks) and swing_lag (the swing foot's
velocity peak moves): the stance feet stay planted."""

from __future__ import annotations

import numpy as np
import pytest

from services.motion.activities import Stand, Walk, draw_gait, draw_subject
from services.motion.gait_params import GaitParams, Subject
from services.motion.procedural import generate
from services.motion.soles import stance_slides
from services.signals import second_difference

SUBJECT = Subject(1.72, 70.0)


def _walk(scale: float, lag: float = 0.0):
    gait = GaitParams(speed=1.1, cadence=108.0, vertical_scale=scale, swing_lag=lag)
    return generate([Stand(0.6), Walk(14, gait), Stand(0.6)], SUBJECT, 60.0)


def test_vertical_scale_lowers_the_peaks_and_keeps_the_feet() -> None:
    full, half = _walk(1.0), _walk(0.5)
    z1, z2 = np.asarray(full.root_pos)[:, 2], np.asarray(half.root_pos)[:, 2]
    mid = slice(len(z1) // 4, 3 * len(z1) // 4)  # steady walking
    assert np.ptp(z2[mid]) < 0.65 * np.ptp(z1[mid])
    assert second_difference(z2, 60.0)[mid].std() < 0.65 * second_difference(z1, 60.0)[mid].std()
    assert np.median(z2[mid]) < np.median(z1[mid])  # the peaks came down, not the dips up
    # the legs still reach the planted feet: no stance sole point slides
    assert max(s[3] for s in stance_slides(half)) <= 0.005
    np.testing.assert_array_equal(full.contact, half.contact)


def test_vertical_scale_is_drawn_and_checked() -> None:
    rng = np.random.default_rng(3)
    scales = [draw_gait(rng, draw_subject(rng), None).vertical_scale for _ in range(200)]
    assert min(scales) >= 0.45 and max(scales) <= 1.0 and np.std(scales) > 0.1
    with pytest.raises(ValueError, match="vertical_scale"):
        GaitParams(vertical_scale=1.5)


def _peak_phase(m) -> float:
    """Median fraction of the left swings at which the ankle moves fastest horizontally."""
    pos = m.global_pose()[0][:, 7, :2]
    speed = np.linalg.norm(np.gradient(pos, 1.0 / m.fps, axis=0), axis=1)
    c = m.contact[:, 0] > 0.5
    off = np.flatnonzero(c[:-1] & ~c[1:]) + 1
    on = np.flatnonzero(~c[:-1] & c[1:]) + 1
    phases = []
    for a in off[1:-1]:
        b = on[on > a][0]
        phases.append((np.argmax(speed[a:b]) + 0.5) / (b - a))
    return float(np.median(phases))


def test_swing_lag_moves_the_velocity_peak_and_keeps_the_feet() -> None:
    base, late, early = _walk(1.0), _walk(1.0, 2.0), _walk(1.0, -1.0)
    assert _peak_phase(late) > _peak_phase(base) + 0.05 > _peak_phase(early) + 0.08
    for m in (late, early):
        assert max(s[3] for s in stance_slides(m)) <= 0.005
        np.testing.assert_array_equal(m.contact, base.contact)
    with pytest.raises(ValueError, match="swing_lag"):
        GaitParams(swing_lag=4.0)
