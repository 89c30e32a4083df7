"""Per-frame plot series of a run (services/analysis/series.py)."""

from __future__ import annotations

import json

import numpy as np
import pytest

from services.analysis import clinical_angles as ca
from services.analysis.series import frame_series, insole_vgrf
from services.body import rotations as rot
from services.sensors.format import Session, SessionMeta


def _session(T: int, fps: float, t0: float = 0.0) -> Session:
    t = t0 + np.arange(T) / fps
    grf = np.stack([100 + 10 * t, 300 - 5 * t], axis=1)
    meta = SessionMeta.model_validate({"subject": {"height_m": 1.7, "mass_kg": 70},
                                       "sample_rate_hz": fps})
    return Session(time=t, imu_ori=np.tile([1.0, 0, 0, 0], (T, 4, 1)),
                   imu_acc=np.zeros((T, 4, 3)), insole_grf=grf,
                   insole_cop=np.zeros((T, 2, 2)), insole_contact=np.ones((T, 2)), meta=meta)


def _result(T: int, fps: float = 60.0) -> dict[str, np.ndarray]:
    rng = np.random.default_rng(3)
    q = rot.quat_normalize(np.tile([1.0, 0, 0, 0], (T, 24, 1)) + 0.2 * rng.normal(size=(T, 24, 4)))
    grf = np.zeros((T, 2, 3))
    grf[:, 0, 2], grf[:, 1, 2] = np.linspace(0, 700, T), 350.0
    source = np.zeros(T)
    source[5:8] = 1
    return {"fps": np.array(fps), "joint_quat": q, "grf": grf,
            "torque": rng.normal(size=(T, 23, 3)) * 20, "source": source,
            "subject_mass_kg": np.array(70.0)}


def test_series_follow_the_clinical_angle_and_moment_conventions() -> None:
    T = 30
    a = _result(T)
    got = frame_series(a, _session(T, 60.0))
    assert got["num_frames"] == T and len(got["time_s"]) == T
    assert got["time_s"][:3] == [0.0, 0.017, 0.033]
    angles = ca.joint_angles(a["joint_quat"])
    moments = ca.joint_moments(a["torque"], a["joint_quat"], 70.0)
    for joint in ("hip", "knee", "ankle"):
        for side in ("left", "right"):
            np.testing.assert_allclose(got["angles_deg"][joint][side],
                                       angles[joint][side][:, 0], atol=6e-4)
            np.testing.assert_allclose(got["moments_nm_per_kg"][joint][side],
                                       moments[joint][side][:, 0], atol=6e-4)
    np.testing.assert_allclose(got["vgrf_n"]["simulated"]["left"], a["grf"][:, 0, 2], atol=6e-4)
    np.testing.assert_allclose(got["vgrf_n"]["insole"]["right"],
                               300 - 5 * np.arange(T) / 60.0, atol=6e-4)
    assert got["body_weight_n"] == pytest.approx(686.7)
    assert got["recovered"][4:9] == [0, 1, 1, 1, 0]
    json.dumps(got)  # JSON-able as it is


def test_insoles_are_resampled_to_the_result_frames() -> None:
    s = _session(100, 100.0, t0=2.0)  # 100 Hz, starting at 2 s
    got = insole_vgrf(s, fps=50.0, num_frames=40)
    assert got.shape == (40, 2)
    np.testing.assert_allclose(got[:, 0], 100 + 10 * (2.0 + np.arange(40) / 50.0))


def test_what_the_run_lacks_is_none() -> None:
    a = _result(10)
    for k in ("grf", "torque", "subject_mass_kg"):
        del a[k]
    got = frame_series(a)
    assert got["vgrf_n"] == {"insole": None, "simulated": None}
    assert got["moments_nm_per_kg"] is None and got["body_weight_n"] is None
    a["joint_quat"][3, 4] = np.nan
    assert frame_series(a)["angles_deg"]["knee"]["left"][3] is None  # NaN is not JSON


@pytest.mark.parametrize("change, message", [
    (lambda a: a.pop("joint_quat"), "no 'joint_quat'"),
    (lambda a: a.update(fps=np.array(0.0)), "fps=0.0 must be positive"),
    (lambda a: a.update(grf=np.zeros((10, 3))), "grf has shape"),
])
def test_bad_results_are_named(change, message: str) -> None:
    a = _result(10)
    change(a)
    with pytest.raises(ValueError, match=message):
        frame_series(a)
