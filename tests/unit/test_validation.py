"""Format v1 validation: one test per problem kind, each also carrying a second, unrelated
problem so that every test checks that all problems are reported together."""

from __future__ import annotations

import numpy as np
import pytest

from services.body.skeleton import SENSOR_NAMES as SKELETON_SENSORS
from services.sensors.example import standing_session
from services.sensors.schema import INSOLE_NAMES, SENSOR_NAMES, Problem, SessionMeta
from services.sensors.validation import describe_runs, validate

COMPANION = "imu_gyro_leftwrist"  # an unknown array: the second problem of each test


def make(seconds: float = 3.0, fps: float = 60.0) -> tuple[dict[str, np.ndarray], dict]:
    """Raw arrays and metadata dict of a valid standing session (copies, free to edit)."""
    s = standing_session(seconds, fps)
    return ({k: v.copy() for k, v in s.arrays().items()}, s.meta.model_dump(exclude_none=True))


def with_companion(raw: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    raw[COMPANION] = np.zeros((raw["imu_ori"].shape[0], 3))
    return raw


def check(raw: dict, meta: dict | None, *expected: str) -> list[Problem]:
    """Validate and assert the problems name exactly the expected fields (with repeats)."""
    problems = validate(raw, meta)
    assert sorted(p.field for p in problems) == sorted(expected), problems
    return problems


def text(problems: list[Problem], field: str) -> str:
    return " | ".join(p.problem for p in problems if p.field == field)


def test_names_agree_with_skeleton() -> None:
    assert (
        SENSOR_NAMES == SKELETON_SENSORS == ("left_wrist", "right_wrist", "left_foot", "right_foot")
    )
    assert INSOLE_NAMES == ("left", "right")


def test_valid_session_has_no_problems() -> None:
    raw, meta = make()
    assert validate(raw, meta) == []


def test_missing_arrays() -> None:
    raw, meta = make()
    del raw["imu_acc"], raw["insole_cop"]
    probs = check(with_companion(raw), meta, "imu_acc", "insole_cop", COMPANION)
    assert "missing" in text(probs, "imu_acc") and "m/s²" in text(probs, "imu_acc")
    assert "missing" in text(probs, "insole_cop")


def test_wrong_trailing_dims() -> None:
    raw, meta = make()
    raw["imu_acc"] = raw["imu_acc"][:, :, 0]
    raw["insole_cop"] = raw["insole_cop"][:, :, :1]
    probs = check(with_companion(raw), meta, "imu_acc", "insole_cop", COMPANION)
    assert "180×4" in text(probs, "imu_acc") and "T×4×3" in text(probs, "imu_acc")
    assert "180×2×1" in text(probs, "insole_cop")


def test_frame_count_mismatch() -> None:
    raw, meta = make()
    raw["insole_grf"] = raw["insole_grf"][:-5]
    probs = check(with_companion(raw), meta, "insole_grf", COMPANION)
    assert "175 frames" in text(probs, "insole_grf") and "time has 180" in text(probs, "insole_grf")


def test_non_finite_runs_named_by_sensor_and_frames() -> None:
    raw, meta = make()
    raw["imu_acc"][30:42, 0, 1] = np.nan
    raw["imu_acc"][100, 3, :] = np.inf
    raw["imu_acc"][110:113, 3, 2] = np.nan
    probs = check(with_companion(raw), meta, "imu_acc", "imu_acc", COMPANION)
    msg = text(probs, "imu_acc")
    assert "12 non-finite samples in frames 30–41 (left_wrist)" in msg
    assert "4 non-finite samples in frames 100, 110–112 (right_foot)" in msg


def test_time_not_strictly_increasing() -> None:
    raw, meta = make()
    raw["time"][57] = raw["time"][56]
    probs = check(with_companion(raw), meta, "time", COMPANION)
    assert "not strictly increasing" in text(probs, "time") and "frame 57" in text(probs, "time")


def test_shorter_than_one_second() -> None:
    raw, meta = make(seconds=0.5)
    probs = check(with_companion(raw), meta, "time", COMPANION)
    assert "0.5 s" in text(probs, "time") and "at least 1 s" in text(probs, "time")


def test_longer_than_two_hours() -> None:
    raw, meta = make(seconds=2 * 3600 + 60, fps=10.0)
    probs = check(with_companion(raw), meta, "time", COMPANION)
    assert "2.02 h" in text(probs, "time") and "at most 2 h" in text(probs, "time")


def test_missing_subject() -> None:
    raw, meta = make()
    del meta["subject"]
    probs = check(with_companion(raw), meta, "meta.subject", COMPANION)
    assert "height_m" in text(probs, "meta.subject")
    check(with_companion(raw), None, "meta.subject", COMPANION)  # no metadata at all


@pytest.mark.parametrize("height", [175.0, 0.3])
def test_height_out_of_range(height: float) -> None:
    raw, meta = make()
    meta["subject"]["height_m"] = height
    probs = check(with_companion(raw), meta, "meta.subject.height_m", COMPANION)
    assert "between 0.5 and 2.5 m" in text(probs, "meta.subject.height_m")
    assert ("centimetres" in text(probs, "meta.subject.height_m")) == (height > 100)


def test_mass_out_of_range() -> None:
    raw, meta = make()
    meta["subject"]["mass_kg"] = 400
    raw["insole_grf"][:, 0] = -50.0
    probs = check(raw, meta, "meta.subject.mass_kg", "insole_grf")
    assert "400 kg" in text(probs, "meta.subject.mass_kg")
    assert "between 10 and 300 kg" in text(probs, "meta.subject.mass_kg")
    assert "181.4 kg" in text(probs, "meta.subject.mass_kg")  # 400 lb


def test_quaternions_far_from_unit_norm() -> None:
    raw, meta = make()
    raw["imu_ori"][10:20, 2] *= 2.0
    raw["imu_ori"][:, 0] *= 1.05  # within tolerance: fine
    probs = check(with_companion(raw), meta, "imu_ori", COMPANION)
    msg = text(probs, "imu_ori")
    assert "10 samples far from unit norm in frames 10–19 (left_foot)" in msg
    assert "normalise" in msg


def test_acceleration_beyond_16g() -> None:
    raw, meta = make()
    raw["imu_acc"][50:60, 3, 0] = 200.0
    probs = check(with_companion(raw), meta, "imu_acc", COMPANION)
    msg = text(probs, "imu_acc")
    assert "beyond 16 g" in msg and "frames 50–59 (right_foot)" in msg and "unit" in msg


def test_gravity_left_in() -> None:
    raw, meta = make()
    raw["imu_acc"][..., 2] = 9.81
    probs = check(with_companion(raw), meta, "imu_acc", COMPANION)
    assert "gravity appears to be left in" in text(probs, "imu_acc")


def test_values_in_g_with_gravity() -> None:
    raw, meta = make(seconds=12.0)
    raw["imu_acc"][..., 2] = 1.0
    probs = check(with_companion(raw), meta, "imu_acc", COMPANION)
    assert "units of g" in text(probs, "imu_acc")


def test_negative_force() -> None:
    raw, meta = make()
    raw["insole_grf"][20:30, 1] = -50.0
    raw["insole_grf"][40:50, 0] = -3.0  # sensor offset within tolerance: fine
    probs = check(with_companion(raw), meta, "insole_grf", COMPANION)
    msg = text(probs, "insole_grf")
    assert "10 negative force samples in frames 20–29 (right)" in msg and "re-zero" in msg


def test_unknown_array_names() -> None:
    raw, meta = make()
    raw["imu_gyro_leftwrist"] = np.zeros((180, 3))
    raw["imu_accel"] = np.zeros((180, 4, 3))
    raw["truth_local_quat"] = np.zeros((7, 1))  # truth_* is ignored, whatever its shape
    meta["subject"]["height_m"] = 5.0
    probs = check(raw, meta, "imu_gyro_leftwrist", "imu_accel", "meta.subject.height_m")
    assert "unknown array name" in text(probs, "imu_gyro_leftwrist")
    assert "did you mean imu_acc?" in text(probs, "imu_accel")


def test_unknown_sensor_names_in_devices() -> None:
    raw, meta = make()
    meta["devices"]["left_wirst"] = {"model": "watch"}
    probs = check(with_companion(raw), meta, "meta.devices.left_wirst", COMPANION)
    assert "did you mean left_wrist?" in text(probs, "meta.devices.left_wirst")
    meta["devices"] = [{"name": "left", "model": "insole"}, {"name": "pelvis"}]
    check(with_companion(raw), meta, "meta.devices.pelvis", COMPANION)


def test_device_list_is_accepted() -> None:
    raw, meta = make()
    meta["devices"] = [{"name": "left_wrist", "model": "watch"}, {"name": "right", "sn": "7"}]
    assert validate(raw, meta) == []
    assert SessionMeta.model_validate(meta).devices["right"] == {"sn": "7"}


def test_cop_beyond_limit() -> None:
    raw, meta = make()
    raw["insole_cop"][:, 0, 0] = 45.0  # millimetres
    probs = check(with_companion(raw), meta, "insole_cop", COMPANION)
    msg = text(probs, "insole_cop")
    assert "180 samples beyond ±0.3 m in frames 0–179 (left)" in msg and "mm or cm" in msg


def test_contact_not_zero_or_one() -> None:
    raw, meta = make()
    raw["insole_contact"][5:8, 0] = 0.5
    probs = check(with_companion(raw), meta, "insole_contact", COMPANION)
    msg = text(probs, "insole_contact")
    assert "3 samples other than 0 or 1 in frames 5–7 (left)" in msg and "0.5" in msg


def test_sample_rate_out_of_range() -> None:
    raw, meta = make()
    del raw["time"]
    meta["sample_rate_hz"] = 5000
    probs = check(with_companion(raw), meta, "meta.sample_rate_hz", COMPANION)
    assert "10–2000 Hz" in text(probs, "meta.sample_rate_hz")
    raw, meta = make()
    raw["time"] = np.arange(180) / 5.0  # the rate seen in the time stamps
    del meta["sample_rate_hz"]
    probs = check(with_companion(raw), meta, "time", COMPANION)
    assert "5 Hz" in text(probs, "time")


def test_sample_rate_disagrees_with_time() -> None:
    raw, meta = make()
    meta["sample_rate_hz"] = 100.0
    probs = check(with_companion(raw), meta, "meta.sample_rate_hz", COMPANION)
    assert "disagrees" in text(probs, "meta.sample_rate_hz")


def test_time_absent_without_sample_rate() -> None:
    raw, meta = make()
    del raw["time"]
    assert validate(raw, meta) == []  # sample_rate_hz stands in for time
    del meta["sample_rate_hz"]
    probs = check(with_companion(raw), meta, "time", COMPANION)
    assert "sample_rate_hz" in text(probs, "time")


def test_pressure_cells_checked() -> None:
    raw, meta = make()
    del raw["insole_grf"], raw["insole_cop"]
    raw["insole_pressure"] = np.full((180, 2, 3), 50.0)
    assert check(with_companion(raw), meta, "insole_cells", COMPANION)  # cells missing
    raw["insole_cells"] = np.array([[0.0, 0.0, 1e-4], [0.1, 0.0, 0.0], [0.5, 0.0, 1e-4]])
    raw["insole_pressure"][3, 1, 0] = -20.0
    probs = check(
        with_companion(raw), meta, "insole_cells", "insole_cells", "insole_pressure", COMPANION
    )
    assert "area ≤ 0 (rows 1)" in text(probs, "insole_cells")
    assert "frame 3 (right)" in text(probs, "insole_pressure")


def test_unknown_metadata_fields() -> None:
    raw, meta = make()
    meta["samplerate_hz"] = 60
    meta["subject"]["weight"] = 70
    probs = check(with_companion(raw), meta, "meta.samplerate_hz", "meta.subject.weight", COMPANION)
    assert "did you mean sample_rate_hz?" in text(probs, "meta.samplerate_hz")


def test_many_problems_reported_together() -> None:
    raw, meta = make()
    raw["imu_acc"][30:42, 0] = np.nan
    raw["insole_grf"][:, 1] = -100.0
    raw["insole_contact"][0, 0] = 2.0
    raw["time"][90] = 0.0
    meta["subject"]["height_m"] = 0.1
    meta["subject"]["mass_kg"] = "seventy"
    check(
        with_companion(raw),
        meta,
        "imu_acc",
        "insole_grf",
        "insole_contact",
        "time",
        "meta.subject.height_m",
        "meta.subject.mass_kg",
        COMPANION,
    )


def test_non_numeric_array() -> None:
    raw, meta = make()
    raw["insole_grf"] = np.array([["a", "b"]] * 180)
    probs = check(with_companion(raw), meta, "insole_grf", COMPANION)
    assert "numbers" in text(probs, "insole_grf")


def test_describe_runs() -> None:
    mask = np.zeros(100, bool)
    mask[[3, 10, 11, 12, 20, 30, 40, 50]] = True
    assert describe_runs(mask) == "frames 3, 10–12, 20, 30 and 2 more run(s)"
    assert describe_runs(np.array([False, True])) == "frame 1"
