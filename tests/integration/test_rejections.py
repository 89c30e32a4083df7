"""Every validation problem of format v1 arrives as a 422 field error, oversized uploads get
413, and nothing a rejected upload touched remains (no blob, no row, no temporary file)."""

from __future__ import annotations

import json
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest
from platform_stack import Stack

from services.sensors.example import standing_session

pytestmark = pytest.mark.slow

Raw = dict[str, np.ndarray]
Meta = dict


def _set(path: tuple, value) -> Callable[[Raw, Meta], None]:  # noqa: ANN001
    def edit(_: Raw, meta: Meta) -> None:
        target = meta
        for k in path[:-1]:
            target = target[k]
        target[path[-1]] = value
    return edit


def _arr(fn: Callable[[Raw], None]) -> Callable[[Raw, Meta], None]:
    return lambda raw, _: fn(raw)


def _nan(raw: Raw) -> None:
    raw["imu_acc"][30:42, 0, 1] = np.nan


def _time(raw: Raw) -> None:
    raw["time"][57] = raw["time"][56]


def _quat(raw: Raw) -> None:
    raw["imu_ori"][10:20, 2] *= 2.0


def _neg(raw: Raw) -> None:
    raw["insole_grf"][20:30, 1] = -50.0


def _contact(raw: Raw) -> None:
    raw["insole_contact"][5:8, 0] = 0.5


def _no_time(raw: Raw) -> None:
    del raw["time"]


# (case, edit, fields that must be reported)
CASES: list[tuple[str, Callable[[Raw, Meta], None], set[str]]] = [
    ("missing arrays", _arr(lambda r: [r.pop("imu_acc"), r.pop("insole_cop")]),
     {"imu_acc", "insole_cop"}),
    ("wrong trailing dims", _arr(lambda r: r.update(imu_acc=r["imu_acc"][:, :, 0])),
     {"imu_acc"}),
    ("frame count mismatch", _arr(lambda r: r.update(insole_grf=r["insole_grf"][:-5])),
     {"insole_grf"}),
    ("non-finite samples", _arr(_nan), {"imu_acc"}),
    ("time not increasing", _arr(_time), {"time"}),
    ("quaternions far from unit", _arr(_quat), {"imu_ori"}),
    ("acceleration beyond 16 g", _arr(lambda r: r["imu_acc"].__setitem__((slice(50, 60), 3, 0),
                                                                        200.0)), {"imu_acc"}),
    ("gravity left in", _arr(lambda r: r["imu_acc"].__setitem__((Ellipsis, 2), 9.81)),
     {"imu_acc"}),
    ("negative force", _arr(_neg), {"insole_grf"}),
    ("unknown array names", _arr(lambda r: r.update(imu_accel=np.zeros((180, 4, 3)))),
     {"imu_accel"}),
    ("cop in millimetres", _arr(lambda r: r["insole_cop"].__setitem__((Ellipsis, 0), 45.0)),
     {"insole_cop"}),
    ("contact not 0/1", _arr(_contact), {"insole_contact"}),
    ("non-numeric array", _arr(lambda r: r.update(insole_grf=np.array([["a", "b"]] * 180))),
     {"insole_grf"}),
    ("missing subject", lambda _, m: m.pop("subject"), {"meta.subject"}),
    ("height in cm", _set(("subject", "height_m"), 175.0), {"meta.subject.height_m"}),
    ("implausible mass", _set(("subject", "mass_kg"), 400), {"meta.subject.mass_kg"}),
    ("unknown device", _set(("devices", "left_wirst"), {"model": "watch"}),
     {"meta.devices.left_wirst"}),
    ("sample rate disagrees", _set(("sample_rate_hz",), 100.0), {"meta.sample_rate_hz"}),
    ("unknown metadata field", _set(("samplerate_hz",), 60), {"meta.samplerate_hz"}),
    ("no time, no rate", lambda r, m: (_no_time(r), m.pop("sample_rate_hz")), {"time"}),
]


def _session(tmp: Path, edit: Callable[[Raw, Meta], None] | None, seconds: float = 3.0) -> Path:
    s = standing_session(seconds)
    raw = {k: v.copy() for k, v in s.arrays().items()}
    meta = s.meta.model_dump(exclude_none=True)
    if edit is not None:
        edit(raw, meta)
    path = tmp / "bad.npz"
    np.savez(path, **raw, meta=np.array(json.dumps(meta)))
    return path


def _snapshot(stack: Stack) -> tuple:
    with stack.client() as c:
        return (c.get("/sessions")["total"], c.get("/runs")["total"],
                c.get("/subjects")["total"], stack.blob_keys(), stack.tmp_files())


@pytest.mark.parametrize(("case", "edit", "fields"), CASES, ids=[c[0] for c in CASES])
def test_validation_problem_is_a_field_error(stack: Stack, tmp_path: Path, case: str,
                                             edit: Callable, fields: set[str]) -> None:
    before = _snapshot(stack)
    path = _session(tmp_path, edit)
    with stack.client() as c:
        r = c.http.post("/api/v1/sessions", files={"file": ("bad.npz", path.read_bytes())},
                        data={"metadata": json.dumps({"subject_code": "never-made"})})
    assert r.status_code == 422, r.text
    body = r.json()
    reported = {p["field"] for p in body["problems"]}
    assert fields <= reported, body
    assert all(p["problem"] for p in body["problems"])
    assert _snapshot(stack) == before


def test_metadata_problems_are_reported_with_the_file_problems(stack: Stack,
                                                               tmp_path: Path) -> None:
    before = _snapshot(stack)
    path = _session(tmp_path, _arr(_nan))
    meta = {"subject_code": "", "recorded_at": "2026-01-01T10:00:00", "colour": "red"}
    with stack.client() as c:
        r = c.http.post("/api/v1/sessions", files={"file": ("bad.npz", path.read_bytes())},
                        data={"metadata": json.dumps(meta)})
        assert r.status_code == 422
        assert {p["field"] for p in r.json()["problems"]} == {
            "metadata.subject_code", "metadata.recorded_at", "metadata.colour", "imu_acc"}
        r = c.http.post("/api/v1/sessions", files={"file": ("s.npz", b"PK")},
                        data={"metadata": "{not json"})
        assert {p["field"] for p in r.json()["problems"]} == {"metadata", "file"}
        r = c.http.post("/api/v1/sessions", files={"file": ("s.txt", b"1,2,3")})
        assert r.status_code == 422 and "extension" in r.json()["problems"][0]["problem"]
        r = c.http.post("/api/v1/sessions", data={"metadata": "{}"})
        assert r.status_code == 422 and r.json()["problems"][0]["field"] == "file"
    assert _snapshot(stack) == before


def test_oversized_uploads_get_413_and_leave_nothing(stack: Stack) -> None:
    before = _snapshot(stack)
    big = b"\0" * (3_000_000 + 1)  # GRIP_MAX_UPLOAD_MB=3 in the test stacks
    with stack.client() as c:
        r = c.http.post("/api/v1/sessions", files={"file": ("big.npz", big)})
        assert r.status_code == 413, r.text
        assert "3 MB" in r.json()["detail"]
        huge = b"\0" * 5_000_000  # over the limit with the multipart slack: refused up front
        r = c.http.post("/api/v1/sessions", files={"file": ("huge.npz", huge)})
        assert r.status_code == 413
    assert _snapshot(stack) == before


def test_a_valid_csv_upload_is_accepted(stack: Stack, tmp_path: Path) -> None:
    from services.sensors.format import write_session

    path = write_session(standing_session(2.5, fps=100.0), tmp_path / "standing.csv")
    with stack.client() as c:
        code, body = c.upload(path, {"notes": "csv"})
        assert code == 201 and body["session"]["format"] == "csv"
        assert body["session"]["sample_rate_hz"] == pytest.approx(100.0)
        assert body["session"]["duration_s"] == pytest.approx(2.5, abs=0.02)
        assert body["run"]["status"] in ("queued", "running", "succeeded", "failed")
