"""A walk's vertical_scale (the pelvis excursion shrinks), swing_lag (the swing foot's
velocity peak moves), landing_lead (the swing foot comes down earlier), lift_rate (the heel
rises later and faster) and lift_peak (the foot is highest earlier in swing): the stance feet
stay planted."""

from __future__ import annotations

import numpy as np
import pytest

from services.body.skeleton import JOINT_INDEX
from services.motion.activities import Stand, Walk, draw_gait, draw_subject
from services.motion.foot_motion import LANDING_LEAD_MAX, landing_progress
from services.motion.gait_params import GaitParams, Subject
from services.motion.procedural import generate
from services.motion.soles import stance_slides
from services.signals import second_difference

SUBJECT = Subject(1.72, 70.0)


def _walk(scale: float, lag: float = 0.0, lead: float = 0.0, rate: float = 2.5,
          peak: float = 1.0 / 3.0):
    gait = GaitParams(speed=1.1, cadence=108.0, vertical_scale=scale, swing_lag=lag,
                      landing_lead=lead, lift_rate=rate, lift_peak=peak)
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


def test_landing_progress_keeps_the_ends_and_is_monotonic() -> None:
    s = np.linspace(0.0, 1.0, 20001)
    for lead in (0.05, LANDING_LEAD_MAX):
        u = landing_progress(s, np.full_like(s, lead))
        assert u[0] == 0.0 and u[-1] == 1.0
        du = np.diff(u) / np.diff(s)
        assert du.min() > 0.0  # monotonic
        assert abs(du[0] - 1.0) < 1e-3 and abs(du[-1] - 1.0) < 1e-3  # end rates kept
        assert u[15000] > s[15000] + 0.9 * lead  # three quarters in, the lead is near its peak


def _late_swing(m) -> tuple[float, float]:
    """Median over the left swings of the ankle's height above its touch-down height at 85 %
    of swing (m) and of the largest upward acceleration in the last half of swing (m/s²)."""
    z = m.global_pose()[0][:, 7, 2]
    acc = second_difference(z, m.fps)
    c = m.contact[:, 0] > 0.5
    off = np.flatnonzero(c[:-1] & ~c[1:]) + 1
    on = np.flatnonzero(~c[:-1] & c[1:]) + 1
    height, stop = [], []
    for a in off[1:-1]:
        b = on[on > a][0]
        height.append(z[a + int(0.85 * (b - a))] - z[b])
        stop.append(acc[a + (b - a) // 2:b].max())
    return float(np.median(height)), float(np.median(stop))


def test_landing_lead_brings_the_foot_down_earlier_and_keeps_the_feet() -> None:
    base, lead = _walk(1.0), _walk(1.0, lead=0.14)
    h0, a0 = _late_swing(base)
    h1, a1 = _late_swing(lead)
    assert h1 < 0.6 * h0  # closer to the floor late in swing
    assert a1 > 1.5 * a0  # a harder stop of the descent
    assert max(s[3] for s in stance_slides(lead)) <= 0.005
    np.testing.assert_array_equal(lead.contact, base.contact)


def test_landing_lead_is_drawn_and_checked() -> None:
    rng = np.random.default_rng(5)
    leads = [draw_gait(rng, draw_subject(rng), None).landing_lead for _ in range(200)]
    assert min(leads) >= 0.0 and max(leads) <= LANDING_LEAD_MAX and np.std(leads) > 0.03
    with pytest.raises(ValueError, match="landing_lead"):
        GaitParams(landing_lead=0.2)


def _lift_off_speed(m) -> float:
    """Median horizontal speed (m/s) of the left ankle over the last frame before lift-off."""
    pos = m.global_pose()[0][:, 7, :2]
    c = m.contact[:, 0] > 0.5
    off = np.flatnonzero(c[:-1] & ~c[1:])
    return float(np.median([np.linalg.norm(pos[a + 1] - pos[a]) * m.fps for a in off[1:-1]]))


def test_lift_rate_speeds_the_ankle_at_toe_off_and_keeps_the_feet() -> None:
    base, fast = _walk(1.0), _walk(1.0, rate=6.0)
    assert _lift_off_speed(fast) > 1.3 * _lift_off_speed(base)
    assert max(s[3] for s in stance_slides(fast)) <= 0.005
    np.testing.assert_array_equal(fast.contact, base.contact)
    rng = np.random.default_rng(7)
    rates = [draw_gait(rng, draw_subject(rng), None).lift_rate for _ in range(200)]
    assert min(rates) >= 2.5 and max(rates) <= 6.0 and np.std(rates) > 0.5
    with pytest.raises(ValueError, match="lift_rate"):
        GaitParams(lift_rate=7.0)


def _height_peak_phase(m) -> float:
    """Median fraction of the left swings at which the ankle is highest."""
    z = m.global_pose()[0][:, 7, 2]
    c = m.contact[:, 0] > 0.5
    off = np.flatnonzero(c[:-1] & ~c[1:]) + 1
    on = np.flatnonzero(~c[:-1] & c[1:]) + 1
    return float(np.median([(np.argmax(z[a:on[on > a][0]]) + 0.5) / (on[on > a][0] - a)
                            for a in off[1:-1]]))


def test_lift_peak_raises_the_foot_earlier_and_keeps_the_knee_and_feet() -> None:
    base, early = _walk(1.0), _walk(1.0, peak=0.15, lead=0.1)
    assert _height_peak_phase(early) < _height_peak_phase(base) - 0.08
    knee = JOINT_INDEX["left_knee"]
    flex = [np.degrees(2 * np.arccos(np.clip(np.abs(m.local_quat[:, knee, 0]), 0, 1))).max()
            for m in (base, early)]
    assert abs(flex[1] - flex[0]) < 5.0  # the lift still bends the knee to its swing peak
    assert max(s[3] for s in stance_slides(early)) <= 0.005
    np.testing.assert_array_equal(early.contact, base.contact)
    rng = np.random.default_rng(9)
    peaks = [draw_gait(rng, draw_subject(rng), None).lift_peak for _ in range(200)]
    assert min(peaks) >= 0.15 and max(peaks) <= 1.0 / 3.0 and np.std(peaks) > 0.03
    with pytest.raises(ValueError, match="lift_peak"):
        GaitParams(lift_peak=0.1)
