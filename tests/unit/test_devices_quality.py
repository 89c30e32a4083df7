"""The calibration quality stored with a raw recording's session: its residuals per device,
and warnings naming the ones past the limits (the session is still calibrated)."""

from __future__ import annotations

import numpy as np

from services.motion.activities import Stand, Walk
from services.motion.gait_params import GaitParams, Subject
from services.motion.procedural import generate
from services.sensors.devices import calibrate
from services.sensors.devices.quality import LIMITS, warnings
from services.sensors.devices.simulate import simulate
from services.sensors.format import read_session, write_session


def _recording(seed: int = 2):
    m = generate([Stand(3.0), Walk(12, GaitParams(speed=1.2)), Stand(1.0)],
                 Subject(1.72, 70.0), 240.0)
    return simulate(m, np.random.default_rng(seed))


def test_a_clean_recording_has_its_residuals_and_no_warnings(tmp_path):
    cal = calibrate(_recording().raw)
    q = cal.quality
    for imu in ("left_wrist", "right_wrist", "left_foot", "right_foot"):
        assert 0 <= q[imu]["gravity_axis_deg"] < LIMITS["gravity_axis_deg"]
        assert 0 <= q[imu]["heading_spread_deg"] < LIMITS["heading_spread_deg"]
    for side in ("left", "right"):
        assert 0.9 < q[side]["body_weight_ratio_single_support"] < 1.1
        assert 0.4 < q[side]["quiet_stance_share"] < 0.6
    assert not any("warnings" in v for v in q.values())
    # stored with the session: its file's metadata carries them
    write_session(cal.session, tmp_path / "s.npz")
    back = read_session(tmp_path / "s.npz").meta.devices
    assert back["right"]["calibration"] == q["right"]
    assert back["left_foot"]["calibration"]["clock_method"] == "1 sync event"


def test_an_insole_reading_high_is_flagged_by_name():
    sim = _recording()
    sim.raw.insoles["right"].pressure *= 3.0  # a wrong gain or cell map on one insole
    q = calibrate(sim.raw).quality
    right = " ".join(q["right"]["warnings"])
    assert "body weights in single support" in right and "still standing" in right
    assert any("still standing" in w for w in q["left"]["warnings"])
    assert "warnings" not in q["left_wrist"]


def test_the_warnings_say_which_residual_and_why():
    assert warnings({"gravity_axis_deg": 0.5, "heading_spread_deg": 3.0}) == []
    w = warnings({"gravity_axis_deg": 4.2, "heading_spread_deg": 14.0})
    assert len(w) == 2 and "gravity axis 4.2°" in w[0] and "not straight" in w[1]
    assert "unchecked" in warnings({"body_weight_ratio_single_support": None})[0]
    assert "leaned on one foot" in warnings({"quiet_stance_share": 0.8})[0]
    assert warnings({"clock_events": 2, "clock_spread_ms": 1.5}) == []
    assert "disagree with the foot IMU's impacts by 14.0 ms" in \
        warnings({"clock_events": 2, "clock_spread_ms": 14.0})[0]
