"""An insole without an IMU of its own, on its own clock (injected offset up to 2 s and drift up
to 100 ppm against its foot IMU): aligned by the stomp in its force against the foot IMU's
impacts, to about a millisecond, with the events and their spread in the calibration quality;
a force without the event, or one pairing two ways, is refused."""

from __future__ import annotations

from functools import cache

import numpy as np
import pytest

from services.motion.activities import Stand, Walk
from services.motion.gait_params import GaitParams, Subject
from services.motion.procedural import generate
from services.sensors.devices import DeviceImportError, calibrate, read_generic
from services.sensors.devices import align as al
from services.sensors.devices.generic import write_generic
from services.sensors.devices.simulate import simulate

SIDES = ("left", "right")
TAP_S = 1.0  # the stomp, true time


@cache
def _motion():
    return generate([Stand(3.0), Walk(12, GaitParams(speed=1.2)), Stand(1.0)],
                    Subject(1.68, 64.0), 240.0)


def _recording(seed: int):
    """The simulated recording with each insole's IMU moved to a separate foot IMU and the
    insole put on a clock of its own: t_insole = (1 + drift)·t_foot + offset."""
    sim = simulate(_motion(), np.random.default_rng(seed), imu_rate=104.0)
    rng = np.random.default_rng(1000 + seed)
    injected = {}
    for side in SIDES:
        ins = sim.raw.insoles[side]
        sim.raw.imus[f"{side}_foot"], ins.imu = ins.imu, None
        injected[side] = (float(rng.uniform(-2.0, 2.0)), float(rng.uniform(-100e-6, 100e-6)))
        ins.time = (1.0 + injected[side][1]) * ins.time + injected[side][0]
    return sim, injected


def _clock(cal: dict) -> al.Clock:
    return al.Clock(cal["clock_offset_s"], cal["clock_drift_ppm"] * 1e-6)


def _alignment_error_ms(sim, injected, devices: dict) -> dict[str, float]:
    """Per insole, the largest disagreement (ms) between the insole's and its foot IMU's
    reference-clock times of one instant, over the recording."""
    out = {}
    for side in SIDES:
        t_foot = sim.raw.imus[f"{side}_foot"].time
        offset, drift = injected[side]
        mine = _clock(devices[side]["calibration"]).to_reference((1 + drift) * t_foot + offset)
        theirs = _clock(devices[f"{side}_foot"]["calibration"]).to_reference(t_foot)
        out[side] = float(np.abs(mine - theirs).max() * 1000.0)
    return out


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_an_insole_without_an_imu_is_aligned_by_its_force(seed):
    sim, injected = _recording(seed)
    cal = calibrate(sim.raw)
    devices = cal.session.meta.devices
    errors = _alignment_error_ms(sim, injected, devices)
    assert max(errors.values()) < 2.0, errors  # injected offsets are up to 2000 ms
    for side in SIDES:
        q = devices[side]["calibration"]
        assert q["clock_method"] == f"1 force event paired with {side}_foot's impacts"
        assert q["clock_events"] == 1 and q["clock_spread_ms"] == 0.0
    # the session matches the one calibrated from the insoles with their own IMU
    want = calibrate(simulate(_motion(), np.random.default_rng(seed), imu_rate=104.0).raw)
    w_clock = al.Clock(sim.offsets["left_wrist"], sim.drifts["left_wrist"])
    t_true = w_clock.to_reference(cal.t0 + cal.session.time * (1 + sim.drifts["left_wrist"]))
    t_want = want.t0 + want.session.time  # the left insole's clock is the true one
    bw = 64.0 * 9.81
    for k in range(2):
        got = np.interp(t_want, t_true, cal.session.insole_grf[:, k])
        inside = (t_want > t_true[0]) & (t_want < t_true[-1])
        rms = np.sqrt(((got - want.session.insole_grf[:, k])[inside] ** 2).mean())
        assert rms < 0.01 * bw, (k, rms / bw)


def _true_time(sim, side: str) -> np.ndarray:
    """The true times of the insole's samples (its foot IMU's, sampled together)."""
    dev = f"{side}_insole"
    clock = al.Clock(sim.offsets[dev], sim.drifts[dev])
    return clock.to_reference(sim.raw.imus[f"{side}_foot"].time)


def test_the_generic_layout_carries_an_insole_without_an_imu(tmp_path):
    sim, injected = _recording(1)
    folder = write_generic(sim.raw, tmp_path / "rec", {**sim.rates, "left_foot": 104.0,
                                                       "right_foot": 104.0})
    back = read_generic(folder)
    assert all(back.insoles[side].imu is None for side in SIDES) and not back.shared_clock
    errors = _alignment_error_ms(sim, injected, calibrate(back).session.meta.devices)
    assert max(errors.values()) < 2.0, errors


def test_two_stomps_a_minute_apart_give_the_insole_drift():
    m = generate([Stand(66.0)], Subject(1.7, 70.0), 120.0)
    sim = simulate(m, np.random.default_rng(7), taps=(1.0, 64.0))
    ins = sim.raw.insoles["right"]
    imu, dev = ins.imu, "right_insole"
    offset, drift = 1.3, 80e-6
    t_ins = (1 + drift) * ins.time + offset
    foot = al.Clock(sim.offsets[dev], sim.drifts[dev])  # the foot IMU's clock on the true one
    impacts = foot.to_reference(np.array(al.tap_times(imu.time, imu.acc, imu.gyro,
                                                      al.TAP_THRESHOLD[3])))
    force = ins.pressure.sum(1)
    got = al.insole_clock("right insole", t_ins, force, list(impacts), "right_foot")
    assert got.events == 2 and got.method == "2 force events paired with right_foot's impacts"
    t_true = foot.to_reference(imu.time)
    err = got.to_reference((1 + drift) * (1 + sim.drifts[dev]) * t_true
                           + (1 + drift) * sim.offsets[dev] + offset) - t_true
    assert np.abs(err).max() < 0.002
    assert got.drift == pytest.approx((1 + drift) * (1 + sim.drifts[dev]) - 1, abs=20e-6)


def _flatten(sim, side: str, a: float, b: float) -> None:
    """The insole's pressure held at its value at true time `a` until `b` (no event there)."""
    i, j = np.searchsorted(_true_time(sim, side), [a, b])
    sim.raw.insoles[side].pressure[i:j] = sim.raw.insoles[side].pressure[i]


def test_a_force_without_the_stomp_is_refused():
    sim, _ = _recording(0)
    _flatten(sim, "right", TAP_S - 0.3, TAP_S + 0.3)
    with pytest.raises(DeviceImportError, match=r"right insole: its clock is independent and "
                                                r"it has no IMU of its own.*its force shows "
                                                r"none \(stomp once"):
        calibrate(sim.raw)


def test_a_force_pairing_two_ways_is_refused_as_ambiguous():
    sim, _ = _recording(0)
    ins = sim.raw.insoles["left"]
    # a second force transient, one the foot IMU does not feel
    x = (_true_time(sim, "left") - TAP_S - 1.2) / 0.025
    ins.pressure *= 1.0 + 1.5 * np.clip((1 - 2 * x ** 2) * np.exp(-x ** 2), 0, None)[:, None]
    with pytest.raises(DeviceImportError, match=r"left insole: cannot align its clock to "
                                                r"left_foot: 2 force events and 1 impacts "
                                                r"pair as well at offsets"):
        calibrate(sim.raw)


def test_stomps_at_both_ends_of_a_long_recording_pair_despite_the_drift(monkeypatch):
    # 10 min at 100 ppm: the second stomp's lag is 60 ms off the first's, beyond MATCH_S
    offset, drift, impacts = 1.3, 100e-6, [2.0, 602.0]
    force_events = [offset + (1 + drift) * x for x in impacts]
    monkeypatch.setattr(al, "force_tap_times", lambda t, force: force_events)
    got = al.insole_clock("left insole", np.zeros(2), np.zeros(2), impacts, "left_foot")
    assert got.events == 2
    assert got.offset_s == pytest.approx(offset, abs=1e-6)
    assert got.drift == pytest.approx(drift, abs=1e-9)
