"""Session files: round trips, atomic writes, loading, derivation, resampling and the CLI."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from services.body import rotations as rot
from services.cli import app
from services.sensors import format as fmt
from services.sensors.example import standing_session
from services.sensors.format import (
    Session,
    SessionInvalid,
    load_and_validate,
    load_session,
    read_session,
    resample_session,
    write_session,
)
from services.sensors.insole import contact_threshold, derive_contact, derive_insole_from_cells

F32 = {"rtol": 1.2e-7, "atol": 1e-9}  # float32 precision


def varied_session(T: int = 240, fps: float = 60.0) -> Session:
    """A valid session whose every array varies, with truth arrays."""
    rng = np.random.default_rng(0)
    s = standing_session(T / fps, fps)
    s.imu_ori = rot.quat_normalize(rng.normal(size=(T, 4, 4)))
    s.imu_acc = rng.normal(scale=3.0, size=(T, 4, 3))
    s.insole_grf = rng.uniform(0.0, 800.0, size=(T, 2))
    s.insole_cop = rng.uniform(-0.1, 0.2, size=(T, 2, 2))
    s.insole_contact = (s.insole_grf > 300.0).astype(float)
    s.truth = {"truth_root_pos": rng.normal(size=(T, 3)), "truth_betas": np.arange(10.0)}
    return s


def assert_same(a: Session, b: Session, truth: bool = True) -> None:
    for name in fmt.SESSION_ARRAYS:
        np.testing.assert_allclose(getattr(a, name), getattr(b, name), **F32, err_msg=name)
    assert a.meta == b.meta
    if truth:
        assert a.truth.keys() == b.truth.keys()
        for k in a.truth:
            np.testing.assert_array_equal(a.truth[k], b.truth[k])


# ---------------------------------------------------------------- files


def test_npz_round_trip(tmp_path: Path) -> None:
    s = varied_session()
    path = write_session(s, tmp_path / "s.npz")
    back = read_session(path)
    assert_same(s, back)
    assert load_and_validate(path) == []
    with np.load(path) as z:
        assert json.loads(str(z["meta"]))["subject"]["mass_kg"] == 70.0


def test_csv_round_trip(tmp_path: Path) -> None:
    s = varied_session()
    path = write_session(s, tmp_path / "s.csv")
    lines = path.read_text().splitlines()
    assert lines[0].startswith("# meta: {")
    header = lines[1].split(",")
    assert header[:3] == ["time", "imu_ori_left_wrist_w", "imu_ori_left_wrist_x"]
    assert {"insole_grf_left", "insole_cop_right_y", "insole_contact_right"} <= set(header)
    assert len(header) == 1 + 16 + 12 + 2 + 4 + 2 and len(lines) == 2 + s.num_frames
    back = read_session(path)
    assert_same(s, back, truth=False)
    assert back.truth == {}  # CSV carries no truth arrays
    assert load_and_validate(path) == []


def test_failed_write_leaves_no_partial_file(tmp_path: Path, monkeypatch) -> None:
    s = standing_session()
    target = tmp_path / "s.csv"
    target.write_text("previous upload")

    def broken(f, *args, **kwargs):
        f.write(b"0.0,1.0,")
        raise OSError("disk full")

    monkeypatch.setattr(fmt.np, "savetxt", broken)
    with pytest.raises(OSError, match="disk full"):
        write_session(s, target)
    assert target.read_text() == "previous upload"
    with pytest.raises(OSError):
        write_session(s, tmp_path / "new.csv")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["s.csv"]


def test_write_rejects_unknown_extension(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match="unsupported extension"):
        write_session(standing_session(), tmp_path / "s.txt")


def test_session_checks_shapes() -> None:
    s = standing_session()
    with pytest.raises(ValueError, match="imu_acc has shape"):
        Session(
            s.time,
            s.imu_ori,
            s.imu_acc[:, :3],
            s.insole_grf,
            s.insole_cop,
            s.insole_contact,
            s.meta,
        )
    with pytest.raises(ValueError, match="truth_"):
        Session(
            s.time,
            s.imu_ori,
            s.imu_acc,
            s.insole_grf,
            s.insole_cop,
            s.insole_contact,
            s.meta,
            truth={"pose": np.zeros(3)},
        )


def test_standing_example_properties() -> None:
    s = standing_session(2.5, 100.0)
    assert s.num_frames == 250 and s.fps == pytest.approx(100.0)
    assert s.duration == pytest.approx(2.5)
    np.testing.assert_allclose(s.insole_grf.sum(axis=1), 70.0 * 9.81)


@pytest.mark.parametrize(
    ("name", "content", "expect"),
    [
        ("s.txt", b"hello", "unsupported extension"),
        ("missing.npz", None, "does not exist"),
        ("garbage.npz", b"not a zip at all", "cannot be read"),
        ("empty.csv", b"", "no header"),
    ],
)
def test_unreadable_files_are_problems(tmp_path: Path, name: str, content, expect: str) -> None:
    path = tmp_path / name
    if content is not None:
        path.write_bytes(content)
    problems = load_and_validate(path)
    assert [p.field for p in problems] == ["file"]
    assert expect in problems[0].problem


def test_csv_reading_problems(tmp_path: Path) -> None:
    path = write_session(standing_session(), tmp_path / "s.csv")
    lines = path.read_text().splitlines()
    header = lines[1].split(",")
    drop = header.index("imu_acc_right_foot_z")
    rows = [",".join(c for j, c in enumerate(line.split(",")) if j != drop) for line in lines[1:]]
    rows[0] = rows[0].replace("insole_grf_left", "insole_grfleft")
    cells = rows[5].split(",")
    cells[header.index("time")] = "abc"
    rows[5] = ",".join(cells)
    bad = tmp_path / "bad.csv"
    bad.write_text("# meta: {not json\n" + "\n".join(rows) + "\n")
    problems = load_and_validate(bad)
    by_field = {p.field: p.problem for p in problems}
    assert "not valid JSON" in by_field["meta"]
    assert "imu_acc_right_foot_z" in by_field["imu_acc"]
    assert "did you mean insole_grf_left?" in by_field["insole_grfleft"]
    assert "'abc' is not a number" in by_field["time"] and "line 7" in by_field["time"]
    assert "insole_grf" in by_field  # the left column is gone, so the array is incomplete
    # one problem per cause: the incomplete arrays are not reported missing again
    assert sorted(by_field) == sorted(p.field for p in problems)


def test_load_session_raises_every_problem(tmp_path: Path) -> None:
    s = standing_session()
    s.imu_acc[30:42, 0] = np.nan
    s.insole_grf[:, 1] = -60.0
    path = write_session(s, tmp_path / "bad.npz")
    with pytest.raises(SessionInvalid) as err:
        load_session(path)
    assert {p.field for p in err.value.problems} == {"imu_acc", "insole_grf"}
    assert "frames 30–41 (left_wrist)" in str(err.value)


def test_read_session_needs_every_array(tmp_path: Path) -> None:
    s = standing_session()
    arrays = s.arrays()
    del arrays["insole_contact"]
    path = tmp_path / "raw.npz"
    np.savez(path, **arrays, meta=np.array(s.meta.model_dump_json()))
    with pytest.raises(SessionInvalid, match="insole_contact"):
        read_session(path)
    loaded = load_session(path)  # the ingest path derives it
    np.testing.assert_array_equal(loaded.insole_contact, 1.0)


# ---------------------------------------------------------------- derivation


def test_cells_hand_computed() -> None:
    cells = np.array([[0.0, 0.0, 1e-4], [0.1, 0.02, 2e-4], [0.2, -0.01, 1e-4]])
    p = np.zeros((2, 2, 3))
    p[0, 0] = [100.0, 50.0, 0.0]  # 10 N + 10 N + 0 N
    p[1, 0] = [200.0, -3.0, 400.0]  # 20 N + 0 N (negative reads as 0) + 40 N
    grf, cop, contact = derive_insole_from_cells(p, cells)
    np.testing.assert_allclose(grf, [[20.0, 0.0], [60.0, 0.0]])
    np.testing.assert_allclose(cop[0, 0], [0.05, 0.01])
    np.testing.assert_allclose(cop[1, 0], [40.0 * 0.2 / 60.0, 40.0 * -0.01 / 60.0])
    np.testing.assert_array_equal(cop[:, 1], 0.0)  # unloaded foot
    np.testing.assert_array_equal(contact, [[1.0, 0.0], [1.0, 0.0]])
    with pytest.raises(ValueError, match="pressure_kpa has shape"):
        derive_insole_from_cells(p[..., :2], cells)


def test_load_session_derives_from_cells(tmp_path: Path) -> None:
    s = standing_session()
    arrays = {k: v for k, v in s.arrays().items() if not k.startswith("insole")}
    cells = np.array([[0.0, 0.0, 0.004], [0.15, 0.01, 0.004]])  # two 40 cm² cells
    pressure = np.zeros((s.num_frames, 2, 2))
    pressure[:, 0] = [30.0, 10.0]  # 120 N + 40 N
    pressure[:90, 1] = [50.0, 50.0]  # 400 N, then lifted
    path = tmp_path / "cells.npz"
    np.savez(
        path,
        **arrays,
        insole_pressure=pressure,
        insole_cells=cells,
        meta=np.array(s.meta.model_dump_json()),
    )
    loaded = load_session(path)
    np.testing.assert_allclose(loaded.insole_grf[:, 0], 160.0)
    np.testing.assert_allclose(loaded.insole_cop[:, 0], [[0.15 * 40 / 160, 0.01 * 40 / 160]] * 180)
    np.testing.assert_array_equal(loaded.insole_contact[:, 1], [1.0] * 90 + [0.0] * 90)


def test_contact_hysteresis() -> None:
    assert contact_threshold(70.0) == pytest.approx(0.03 * 70 * 9.81)  # 20.6 N
    assert contact_threshold(30.0) == 20.0 and contact_threshold() == 20.0
    f = np.array([0, 15, 25, 15, 11, 9, 15, 30], dtype=float)
    c = derive_contact(np.stack([f, f[::-1]], axis=1), mass_kg=70.0)
    np.testing.assert_array_equal(c[:, 0], [0, 0, 1, 1, 1, 0, 0, 1])
    np.testing.assert_array_equal(c[:, 1], [1, 1, 0, 0, 0, 1, 1, 0])  # 30 15 9 11 15 25 15 0
    start = derive_contact(np.array([[15.0, 15.0], [15.0, 15.0], [30.0, 16.0]]))
    np.testing.assert_array_equal(start, [[1, 1], [1, 1], [1, 1]])  # undecided: first state
    with pytest.raises(ValueError, match="grf has shape"):
        derive_contact(np.zeros((5, 3)))


def test_load_session_derives_contact_with_body_weight(tmp_path: Path) -> None:
    s = standing_session(mass_kg=200.0)  # on at 3 % of 1962 N = 58.9 N, off below 29.4 N
    s.insole_grf[:, 1] = np.where(np.arange(180) < 60, 25.0, 981.0)  # 25 N: on for 70 kg
    arrays = s.arrays()
    del arrays["insole_contact"], arrays["time"]  # sample_rate_hz gives the time
    path = tmp_path / "nocontact.npz"
    np.savez(path, **arrays, meta=np.array(s.meta.model_dump_json()))
    loaded = load_session(path)
    np.testing.assert_array_equal(loaded.insole_contact[:, 1], [0.0] * 60 + [1.0] * 120)
    np.testing.assert_allclose(loaded.time, np.arange(180) / 60.0)


# ---------------------------------------------------------------- resampling


def sine_session(fps: float = 100.0, seconds: float = 3.0) -> Session:
    s = standing_session(seconds, fps)
    t = s.time
    s.imu_acc[:, 1, 2] = np.sin(2 * np.pi * 1.5 * t)
    s.imu_ori[:, 0] = rot.quat_about_z(0.8 * t)  # steady turn, 0.8 rad/s
    s.insole_contact[:, 0] = (t % 1.0) < 0.6
    s.truth = {
        "truth_root_pos": np.stack([t, 2 * t, 0 * t], 1),
        "truth_local_quat": np.broadcast_to(
            rot.quat_about_z(0.5 * t)[:, None], (len(t), 24, 4)
        ).copy(),
        "truth_contact": s.insole_contact.astype(np.int8),
        "truth_betas": np.ones(10),
    }
    return s


def test_resample_100_to_60_keeps_sine_and_unit_quaternions() -> None:
    out = resample_session(sine_session(100.0), 60.0)
    t = out.time
    assert out.num_frames == 180 and out.fps == pytest.approx(60.0)
    assert out.meta.sample_rate_hz == 60.0
    np.testing.assert_allclose(np.diff(t), 1 / 60.0, atol=1e-12)
    err = np.abs(out.imu_acc[:, 1, 2] - np.sin(2 * np.pi * 1.5 * t)).max()
    assert err < (0.01 * 2 * np.pi * 1.5) ** 2 / 8  # linear interpolation bound h²·max|f''|/8
    np.testing.assert_allclose(np.linalg.norm(out.imu_ori, axis=-1), 1.0, atol=1e-12)
    ang = rot.quat_geodesic(out.imu_ori[:, 0], rot.quat_about_z(0.8 * t))
    assert ang.max() < 1e-9  # slerp is exact for a steady turn
    want = (t % 1.0) < 0.6
    assert (out.insole_contact[:, 0] != want).sum() <= 2 * 3  # nearest: ±1 frame per switch
    np.testing.assert_allclose(out.truth["truth_root_pos"][:, 1], 2 * t, atol=1e-12)
    assert (
        rot.quat_geodesic(out.truth["truth_local_quat"][:, 7], rot.quat_about_z(0.5 * t)).max()
        < 1e-9
    )
    assert out.truth["truth_contact"].dtype == np.int8
    np.testing.assert_array_equal(out.truth["truth_betas"], np.ones(10))


def test_resample_same_rate_is_identity() -> None:
    s = standing_session()
    assert resample_session(s, 60.0) is s
    with pytest.raises(ValueError, match="fps"):
        resample_session(s, 0.0)


def test_load_session_resamples_and_normalises(tmp_path: Path) -> None:
    s = sine_session(100.0)
    s.imu_ori[:, 3] *= 1.05  # slightly off unit norm, within tolerance
    loaded = load_session(write_session(s, tmp_path / "s100.npz"))
    assert loaded.fps == pytest.approx(60.0) and loaded.num_frames == 180
    np.testing.assert_allclose(np.linalg.norm(loaded.imu_ori, axis=-1), 1.0, atol=1e-12)
    assert set(loaded.truth) == set(s.truth)


# ---------------------------------------------------------------- CLI


def test_cli_validate(tmp_path: Path) -> None:
    runner = CliRunner()
    good = write_session(standing_session(), tmp_path / "good.npz")
    res = runner.invoke(app, ["validate", str(good)])
    assert res.exit_code == 0, res.output
    assert "valid" in res.output
    bad = standing_session()
    bad.imu_acc[30:42, 0] = np.nan
    bad_path = write_session(bad, tmp_path / "bad.npz")
    res = runner.invoke(app, ["validate", str(bad_path)])
    assert res.exit_code == 2
    assert "imu_acc: 12 non-finite samples in frames 30–41 (left_wrist)" in res.output
    res = runner.invoke(app, ["validate", str(bad_path), "--json"])
    assert res.exit_code == 2
    report = json.loads(res.output)
    assert report["valid"] is False
    assert [p["field"] for p in report["problems"]] == ["imu_acc"]


def test_foreign_archive_member_reported_with_the_rest(tmp_path: Path) -> None:
    import zipfile

    path = tmp_path / "odd.npz"
    with zipfile.ZipFile(path, "w") as z:
        z.writestr("notes.txt", "hello")
    fields = {p.field for p in load_and_validate(path)}
    assert {"notes.txt", "imu_ori", "imu_acc", "meta.subject", "time"} <= fields


def test_a_session_loads_without_its_truth_when_asked(synth_dir):
    from services.sensors.format import load_session

    path = sorted(synth_dir.glob("seq_*.npz"))[0]
    with_truth, without = load_session(path), load_session(path, truth=False)
    assert with_truth.truth and not without.truth
    assert np.array_equal(with_truth.imu_acc, without.imu_acc)
