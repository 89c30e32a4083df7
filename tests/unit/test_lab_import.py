"""Lab import: a C3D written from a known SMPL motion (markers placed on its segments, a force
plate under one stance) comes back as that motion's virtual wearables and truth, in any unit
and with y or z up; the shared real recordings import into valid sessions that agree with the
labs' own joint centres, angles and events; OpenSim pairs match their C3D."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import typer
from typer.testing import CliRunner

from services import lab, signals
from services.analysis import clinical_angles as ca
from services.analysis.gait import analyse
from services.body import rotations as rot
from services.body.skeleton import Skeleton
from services.cli.analysis import register
from services.lab import control as lc
from services.lab.validation import event_errors, import_fidelity, realdata_dir
from services.motion.procedural import generate
from services.result import SubjectSize
from services.sensors import synth
from services.sensors.format import load_and_validate, validate, write_session

SUBJECT = lc.CONTROL_SUBJECT
RATE, ANALOG_RATE = lc.RATE, lc.ANALOG_RATE
REAL = realdata_dir()
needs_real = pytest.mark.skipif(not (REAL / "gaitalytics" / "test_small.c3d").exists(),
                                reason="shared real recordings not present")


@pytest.fixture(scope="module")
def trial() -> lc.ControlTrial:
    return lc.control_trial()


@pytest.fixture(scope="module")
def synthetic(trial, tmp_path_factory):
    """(C3D path, the 100 Hz motion, the same motion at 60 Hz, the plate's stance frames,
    markers, plate, events)."""
    m60 = generate(list(lc.CONTROL_PROGRAMME), SUBJECT, 60.0, heading=0.5, start=(0.3, -0.2))
    path = lc.write_c3d(trial, tmp_path_factory.mktemp("c3d") / "walk.c3d")
    return (path, trial.motion, m60, trial.stance, trial.markers,
            (trial.plate_force, trial.plate_cop, trial.plate_centre), trial.events)


def test_read_c3d_units_events_and_subject(synthetic):
    path, motion, _, _, markers, _, events = synthetic
    rec = lab.read_c3d(path)
    assert rec.rate == RATE and rec.up == "z"
    assert rec.mass_kg == pytest.approx(SUBJECT.mass_kg)
    assert rec.height_m == pytest.approx(SUBJECT.height_m)
    assert np.allclose(rec.markers["LASI"], markers["LASI"], atol=1e-5)
    assert len(rec.events) == len(events)
    assert len(rec.plates) == 1 and rec.plates[0].rate == ANALOG_RATE


def test_session_recovers_the_motion(synthetic, trial):
    path, motion, m60, _, _, _, _ = synthetic
    s = lab.lab_session(lab.read_c3d(path))
    arrays = {k: v for k, v in s.arrays().items() if not k.startswith("truth_")}
    assert validate(arrays, s.meta.model_dump()) == []
    assert s.fps == pytest.approx(60.0) and s.num_frames == m60.num_frames
    t = s.truth
    assert np.abs(t["truth_root_pos"] - m60.root_pos).max() < 0.012
    pos60, glob60 = m60.global_pose()
    for j in (1, 2, 4, 5, 7, 8, 20, 21):
        assert np.abs(t["truth_joint_pos"][:, j] - pos60[:, j]).max() < 0.012, j
    # IMUs: the segments' rotations (up to the virtual devices' calibration: a constant
    # rotation of a few degrees onto the model arm, and the flat-foot levelling) and the
    # sensor points' accelerations
    want = glob60[:, [18, 19, 7, 8]]
    err = np.degrees(rot.quat_geodesic(s.imu_ori, want))
    assert err.mean() < 3.0 and err.max() < 9.0
    acc = signals.second_difference(pos60[:, [20, 21, 7, 8]], 60.0)
    assert np.sqrt(((s.imu_acc - acc) ** 2).mean()) < 0.4
    # the marker segments reproduce the knee flexion
    knee = ca.joint_angles(t["truth_joint_quat"])["knee"]["left"][:, 0]
    knee_true = ca.joint_angles(m60.local_quat)["knee"]["left"][:, 0]
    assert np.sqrt(((knee - knee_true) ** 2).mean()) < 2.0
    control = lc.control_angles(trial, s.num_frames)  # the control's "lab model" angles
    assert control.shape == (s.num_frames, 2, 4, 3)
    assert np.abs(control[:, 0, 2, 0] - knee_true).max() < 1.5  # resampled at 60 Hz
    assert s.meta.devices["left_wrist"]["synthetic"] is False


def test_device_calibration_removes_a_constant_mounting_rotation():
    rng = np.random.default_rng(2)
    reference = rot.quat_normalize(rng.normal(size=(300, 4)))
    mount = rot.axis_angle_to_quat(np.radians([25.0, -10.0, 5.0]))
    measured = rot.quat_mul(reference, rot.quat_conj(np.broadcast_to(mount, (300, 4))))
    fixed = lab.calibrate_to(measured, reference)
    assert np.degrees(rot.quat_geodesic(fixed, reference)).max() < 1e-6
    # feet: a tilted marker frame is levelled where the foot is flat on the ground
    heading = rot.quat_about_z(np.linspace(0.0, 1.0, 300))
    tilt = rot.axis_angle_to_quat(np.radians([6.0, 4.0, 0.0]))
    foot = rot.quat_mul(heading, np.broadcast_to(tilt, (300, 4)))
    level = lab.flat_foot(foot, np.ones(300, bool))
    assert np.degrees(rot.quat_geodesic(level, heading)).max() < 0.5


def test_insole_from_the_plate_and_model_elsewhere(synthetic):
    path, motion, m60, (a, e), _, (force, _, _), _ = synthetic
    s = lab.lab_session(lab.read_c3d(path))
    arrays, _ = synth.clean_signals(motion)
    measured = np.isfinite(s.truth["truth_grf"][:, 0])
    lo, hi = int(np.ceil(a / RATE * 60)) + 3, int(e / RATE * 60) - 3
    assert measured[lo:hi].all() and not np.isfinite(s.truth["truth_grf"][:, 1]).any()
    assert measured.sum() < 0.3 * s.num_frames
    bw = SUBJECT.mass_kg * 9.81
    plate = np.interp(s.time, np.arange(len(force)) / ANALOG_RATE, force[:, 2])
    assert np.abs(s.insole_grf[lo:hi, 0] - plate[lo:hi]).max() < 0.03 * bw
    assert np.array_equal(s.insole_grf[measured, 0], s.truth["truth_grf"][measured, 0])
    cop = np.stack([np.interp(s.time, np.arange(motion.num_frames) / RATE,
                              arrays["insole_cop"][:, 0, k]) for k in range(2)], -1)
    assert np.abs(s.insole_cop[lo:hi, 0] - cop[lo:hi]).max() < 0.015
    # off the plate: contact from the markers, load from the body-weight model
    assert s.insole_grf[~measured, 0].max() > 0.5 * bw
    assert (s.insole_grf[s.insole_contact < 0.5] == 0).all()
    errs = event_errors(s.insole_contact, s.truth["truth_events"], 60.0)
    assert errs["ic_err_ms"] < 50 and errs["to_err_ms"] < 50
    assert s.meta.devices["left"]["plate_coverage_pct"] > 5.0


@pytest.mark.parametrize("units,up,y_screen", [("m", "z", True), ("mm", "y", True),
                                               ("mm", "y", False), ("m", "x", True)])
def test_units_and_vertical_axis(synthetic, trial, tmp_path, units, up, y_screen):
    base = lab.lab_session(lab.read_c3d(synthetic[0]))
    other = lc.write_c3d(trial, tmp_path / "other.c3d", units=units, up=up, y_screen=y_screen)
    rec = lab.read_c3d(other)
    assert rec.up == up
    s = lab.lab_session(rec)
    assert np.abs(s.truth["truth_root_pos"] - base.truth["truth_root_pos"]).max() < 1e-5
    assert np.abs(s.imu_acc - base.imu_acc).max() < 1e-3
    assert np.nanmax(np.abs(s.truth["truth_grf"] - base.truth["truth_grf"])) < 1e-3


def test_import_errors_name_the_problem(synthetic, tmp_path):
    path, *_ = synthetic
    rec = lab.read_c3d(path)
    rec.mass_kg = None
    with pytest.raises(lab.LabImportError, match="--mass"):
        lab.lab_session(rec)
    with pytest.raises(lab.LabImportError, match="cannot resolve"):
        lab.lab_session(lab.read_c3d(path), marker_set="gaitmap_feet")
    bad = tmp_path / "bad.c3d"
    bad.write_bytes(b"not a c3d file at all")
    with pytest.raises(lab.LabImportError, match="C3D"):
        lab.read_c3d(bad)
    with pytest.raises(lab.LabImportError, match="not found"):
        lab.load_marker_set("no_such_set")
    junk = tmp_path / "junk.trc"
    junk.write_text("hello\n")
    with pytest.raises(lab.LabImportError, match="PathFileType"):
        lab.read_trc(junk)
    with pytest.raises(lab.LabImportError, match="up axis"):
        lab.up_rotation("w")


def test_opensim_pair_matches_the_c3d(synthetic, tmp_path):
    path, motion, _, _, markers, (force, cop, _), events = synthetic
    c3d = lab.lab_session(lab.read_c3d(path))
    trc = lab.write_trc(markers, RATE, tmp_path / "walk.trc", units="mm", up="y")
    M = lab.up_rotation("y").T
    t = np.arange(force.shape[0]) / ANALOG_RATE
    cols = ["time"] + [f"ground_force_{k}" for k in ("vx", "vy", "vz", "px", "py", "pz")]
    data = np.column_stack([t, force @ M.T, cop @ M.T])
    mot = tmp_path / "walk_grf.mot"
    mot.write_text(f"walk_grf\nversion=1\nnRows={len(t)}\nnColumns=7\ninDegrees=yes\n"
                   "endheader\n" + "\t".join(cols) + "\n"
                   + "\n".join("\t".join(f"{v:.6f}" for v in row) for row in data) + "\n")
    rec = lab.read_opensim(trc, mot)
    assert rec.up == "y" and rec.rate == pytest.approx(RATE)
    s = lab.lab_session(rec, height_m=SUBJECT.height_m, mass_kg=SUBJECT.mass_kg)
    assert np.abs(s.truth["truth_root_pos"] - c3d.truth["truth_root_pos"]).max() < 1e-4
    assert np.nanmax(np.abs(s.truth["truth_grf"] - c3d.truth["truth_grf"])) < 2.0
    trc_m = lab.write_trc(markers, RATE, tmp_path / "walk_m.trc", units="m", up="y")
    s_m = lab.lab_session(lab.read_opensim(trc_m, mot), height_m=SUBJECT.height_m,
                          mass_kg=SUBJECT.mass_kg)
    assert np.abs(s_m.truth["truth_root_pos"] - s.truth["truth_root_pos"]).max() < 1e-4
    with pytest.raises(lab.LabImportError, match="--height"):
        lab.lab_session(lab.read_opensim(trc, mot))


def test_import_commands(synthetic, tmp_path):
    path, *_ = synthetic
    app = typer.Typer()
    register(app)
    runner = CliRunner()
    out = tmp_path / "session.npz"
    r = runner.invoke(app, ["import", "c3d", str(path), "--out", str(out)])
    assert r.exit_code == 0, r.output
    assert "wrists from arm markers" in r.output
    assert load_and_validate(out) == []
    r = runner.invoke(app, ["import", "c3d", str(tmp_path / "none.c3d"), "--out", str(out)])
    assert r.exit_code == 2 and "no such file" in r.output


@needs_real
def test_real_plug_in_gait_recording():
    s = lab.lab_session(lab.read_c3d(REAL / "gaitalytics" / "test_small.c3d"))
    arrays = {k: v for k, v in s.arrays().items() if not k.startswith("truth_")}
    assert validate(arrays, s.meta.model_dump()) == []
    assert s.meta.subject.mass_kg == pytest.approx(63.6, abs=0.1)
    assert s.meta.devices["left_wrist"]["synthetic"] is False
    # joint centres against Plug-in Gait's own (femur origin = knee, tibia origin = ankle)
    rec = lab.read_c3d(REAL / "gaitalytics" / "test_small.c3d")
    from services.lab.session import _Frames

    fr = _Frames(np.arange(s.num_frames) / 60.0, np.arange(s.num_frames) / 60.0 * rec.rate)
    for j, label in ((4, "LFEO"), (5, "RFEO"), (7, "LTIO"), (8, "RTIO")):
        d = np.linalg.norm(s.truth["truth_joint_pos"][:, j] - fr.linear(rec.markers[label]),
                           axis=-1)
        assert d.mean() < 0.012, label
    fid = import_fidelity(s)
    assert fid["hip_rmse_deg"] < 3.0 and fid["knee_rmse_deg"] < 6.0
    assert fid["ic_err_ms"] < 50 and fid["to_err_ms"] < 50
    assert s.meta.devices["right"]["plate_coverage_pct"] > 30
    assert np.isfinite(s.truth["truth_lab_moments"]).any()


@needs_real
def test_real_treadmill_becomes_overground():
    s = lab.lab_session(lab.read_c3d(REAL / "gaitalytics" / "treadmill_events.c3d"))
    belt = np.hypot(*s.truth["truth_belt_velocity"][:2])
    assert 0.9 < belt < 1.25
    assert s.meta.devices["left_wrist"]["synthetic"] is True
    assert "SYNTHETIC" in s.meta.notes and "treadmill" in s.meta.notes
    t = s.truth
    g = analyse({"fps": 60.0, "root_pos": t["truth_root_pos"],
                 "joint_quat": t["truth_joint_quat"], "joint_pos": t["truth_joint_pos"],
                 "contact": t["truth_contact"]},
                SubjectSize(s.meta.subject.height_m, s.meta.subject.mass_kg))
    assert g["speed_mps"] == pytest.approx(belt, rel=0.05)
    assert sum(g["n_strides"].values()) >= 15
    fid = import_fidelity(s)
    assert fid["ic_err_ms"] < 30 and fid["to_err_ms"] < 30


@needs_real
def test_real_lower_limb_recording_and_its_opensim_grf(tmp_path):
    walk = lab.lab_session(lab.read_c3d(REAL / "kineticstoolkit" / "walk.c3d"))
    assert walk.meta.devices["right_wrist"]["synthetic"] is True
    assert import_fidelity(walk)["knee_rmse_deg"] < 4.0
    c3d_rec = lab.read_c3d(REAL / "gaitalytics" / "test_small.c3d")
    c3d = lab.lab_session(c3d_rec)
    trc = lab.write_trc(c3d_rec.markers, c3d_rec.rate, tmp_path / "test_small.trc",
                        t0=c3d_rec.t0, units="mm", up="y")
    rec = lab.read_opensim(trc, REAL / "gaitalytics" / "test_small_grf.mot")
    s = lab.lab_session(rec, height_m=c3d_rec.height_m, mass_kg=c3d_rec.mass_kg)
    assert np.abs(s.truth["truth_root_pos"] - c3d.truth["truth_root_pos"]).max() < 1e-3
    both = np.isfinite(s.truth["truth_grf"]) & np.isfinite(c3d.truth["truth_grf"])
    assert both.sum() > 0.8 * np.isfinite(c3d.truth["truth_grf"]).sum()
    d = s.truth["truth_grf"][both] - c3d.truth["truth_grf"][both]
    assert np.sqrt((d ** 2).mean()) < 0.02 * c3d.meta.subject.mass_kg * 9.81


@needs_real
def test_real_gaitmap_foot_imus():
    s = lab.read_gaitmap(REAL / "gaitmap")
    arrays = {k: v for k, v in s.arrays().items() if not k.startswith("truth_")}
    assert validate(arrays, s.meta.model_dump()) == []
    errs = event_errors(s.insole_contact, s.truth["truth_events"], 60.0)
    assert errs["ic_err_ms"] < 30 and errs["to_err_ms"] < 40
    # the zero-velocity-updated IMU foot path against the foot markers, stride by stride
    foot, imu = s.truth["truth_foot_pos"], s.truth["truth_imu_foot_pos"]
    rel = []
    for t0, t1, side in s.truth["truth_strides"]:
        a, b, k = int(round(t0 * 60)), int(round(t1 * 60)), int(side)
        want = np.linalg.norm(foot[b, k, :2] - foot[a, k, :2])
        got = np.linalg.norm(imu[b, k, :2] - imu[a, k, :2])
        rel.append(abs(got - want) / want)
    assert len(rel) > 40 and np.mean(rel) < 0.08
    assert s.meta.devices["left_wrist"]["synthetic"] is True


def _as_prediction(s, shift_frames: int = 0, speed_scale: float = 1.0,
                   grf_offset: float = 0.0) -> dict[str, np.ndarray]:
    t = s.truth
    root = t["truth_root_pos"].copy()
    root[:, :2] = root[0, :2] + speed_scale * (root[:, :2] - root[0, :2]) + [5.0, -3.0]
    pos, _ = Skeleton(s.meta.subject.height_m).fk(t["truth_joint_quat"], root)
    contact = np.roll(t["truth_contact"], shift_frames, axis=0)
    grf = np.zeros((s.num_frames, 2, 3))
    grf[..., 2] = np.nan_to_num(t["truth_grf"], nan=0.0) + grf_offset
    return {"fps": np.array(60.0), "root_pos": root, "joint_quat": t["truth_joint_quat"],
            "joint_pos": pos, "contact": contact, "grf": grf}


def test_scores_measure_what_they_say(synthetic):
    from services.lab.validation import score

    s = lab.lab_session(lab.read_c3d(synthetic[0]))
    exact = score(s, _as_prediction(s))
    assert exact["pelvis_err_m"] < 1e-9  # xy aligned at the first frame
    assert exact["speed_err_pct"] < 1e-6 and exact["stride_length_err_pct"] < 1.0
    assert exact["ic_err_ms"] < 10 and exact["vgrf_rmse_pct_bw"] < 0.5
    bw = s.meta.subject.mass_kg * 9.81
    off = score(s, _as_prediction(s, shift_frames=3, speed_scale=1.1, grf_offset=0.1 * bw))
    assert off["speed_err_pct"] == pytest.approx(10.0, abs=1.0)
    assert off["ic_err_ms"] == pytest.approx(50.0, abs=10.0)
    assert off["to_err_ms"] == pytest.approx(50.0, abs=10.0)
    assert off["vgrf_rmse_pct_bw"] == pytest.approx(10.0, abs=0.5)
    assert off["pelvis_err_m"] > 0.1
    # recovered frames carry the insoles' force (built from these plates): not scored
    rec = {**_as_prediction(s, grf_offset=0.1 * bw), "source": np.ones(s.num_frames)}
    recovered = score(s, rec)
    assert recovered["vgrf_rmse_pct_bw"] is None and recovered["vgrf_frames"] == 0


def test_eval_lab_command_writes_the_report(synthetic, tmp_path, monkeypatch):
    from services.lab import validation as vl
    from services.sensors.format import load_session

    def fake(path: Path) -> vl.PlatformRun:
        return vl.PlatformRun(_as_prediction(load_session(path)), ["validate", "kinematics"],
                              "stand-in platform for the test")

    monkeypatch.setattr(vl, "run_platform", fake)
    app = typer.Typer()
    register(app)
    out = tmp_path / "docs" / "validation.md"
    r = CliRunner().invoke(app, ["eval", "lab", str(synthetic[0]), "--out", str(out)])
    assert r.exit_code == 0, r.output
    md = out.read_text()
    assert "| walk |" in md and "Acceptance" in md and "DynamicsNet weights" in md
    assert "pass" in md and "stand-in platform" in md
    # every recording also ran from the later starts, and their spread is reported
    assert "started later" in md and f"| walk | {len(vl.START_OFFSETS_S) + 1} |" in md


def test_a_later_start_that_cannot_run_is_noted_not_raised(synthetic, monkeypatch):
    from services.lab import validation as vl
    from services.sensors.format import load_session

    def fake(path: Path) -> vl.PlatformRun:
        return vl.PlatformRun(_as_prediction(load_session(path)), ["validate"], "")

    rec = vl.recordings_from_paths([synthetic[0]])
    rows = vl.evaluate(rec, predict=fake, start_offsets_s=(0.3, 1000.0))
    assert list(rows[0].starts) == [0.3]
    assert "start +1000 s not run" in rows[0].notes
    assert rows[0].scores["frames_simulated_pct"] is None  # no dynamics: nothing simulated


def test_the_kinematic_baseline_runs_without_dynamics_weights(synthetic, tmp_path,
                                                              monkeypatch):
    from services.lab import validation as vl
    from services.settings import get_settings

    weights = tmp_path / "weights"
    weights.mkdir()
    (weights / "kinematics.pt").symlink_to(get_settings().weights_dir / "kinematics.pt")
    s = lab.lab_session(lab.read_c3d(synthetic[0]))
    path = write_session(s, tmp_path / "walk.npz")
    monkeypatch.setenv("GRIP_WEIGHTS_DIR", str(weights))
    get_settings.cache_clear()
    try:
        run = vl.run_platform(path)
    finally:
        monkeypatch.delenv("GRIP_WEIGHTS_DIR")
        get_settings.cache_clear()
    assert run.stages == ["validate", "kinematics", "analysis"] and "baseline" in run.note
    assert run.arrays["root_pos"].shape == (s.num_frames, 3)


def test_a_session_started_later_keeps_its_truth_in_step(synthetic):
    from services.lab.validation import trim_start

    s = lab.lab_session(lab.read_c3d(synthetic[0]))
    k = 27
    later = trim_start(s, k)
    assert later.num_frames == s.num_frames - k and later.time[0] == 0.0
    np.testing.assert_array_equal(later.truth["truth_root_pos"], s.truth["truth_root_pos"][k:])
    np.testing.assert_array_equal(later.insole_grf, s.insole_grf[k:])
    ev, ev0 = later.truth["truth_events"], s.truth["truth_events"]
    kept = ev0[ev0[:, 0] >= k / s.fps]
    np.testing.assert_allclose(ev[:, 0], kept[:, 0] - k / s.fps)
    np.testing.assert_array_equal(ev[:, 1:], kept[:, 1:])
    with pytest.raises(ValueError, match="cannot start"):
        trim_start(s, s.num_frames)


def _stride_directions(s, path: np.ndarray) -> list[np.ndarray]:
    """Per foot: each labelled stride's direction in `path` (T, 2, 3) less its direction in
    the foot markers, degrees."""
    mk, out = s.truth["truth_foot_pos"], [[], []]
    for t0, t1, side in s.truth["truth_strides"]:
        a, b, k = int(round(t0 * 60)), int(round(t1 * 60)), int(side)
        p, q = path[b, k, :2] - path[a, k, :2], mk[b, k, :2] - mk[a, k, :2]
        out[k].append(np.degrees(np.angle(complex(*p) / complex(*q))))
    return [np.array(d) for d in out]


@needs_real
def test_gaitmap_heading_from_strides_not_the_sensor_mount(tmp_path):
    """The foot IMUs' heading comes from their strides (the raw-device calibration), so a
    sensor mounted turned about the vertical (here ±25° on the instep) gives the same foot
    paths and segment headings; a heading from the heel→toe markers assumes the sensor's x
    axis along the foot and would turn the IMU paths off the markers by the mount angle."""
    src = REAL / "gaitmap"
    for name in ("mocap_sample.csv", "stride_events_sample.csv"):
        (tmp_path / name).write_text((src / name).read_text())
    lines = (src / "imu_sample.csv").read_text().splitlines()
    data = np.genfromtxt(src / "imu_sample.csv", delimiter=",", skip_header=2)
    for side, turn in ((0, 25.0), (1, -25.0)):  # left, right sensor columns
        q = rot.quat_about_z(np.array(np.radians(turn)))
        for first in (1, 7):  # acc x, gyr x of the left sensor; y, z every second column
            cols = [first + side, first + side + 2, first + side + 4]
            data[:, cols] = rot.quat_apply(q, data[:, cols])
    body = "\n".join(",".join(f"{v:.10g}" for v in row) for row in data)
    (tmp_path / "imu_sample.csv").write_text("\n".join(lines[:2]) + "\n" + body + "\n")
    plain, turned = lab.read_gaitmap(src), lab.read_gaitmap(tmp_path)
    for s in (plain, turned):  # the first straight walk (later the gyro's heading drifts)
        for d in _stride_directions(s, s.truth["truth_imu_foot_pos"]):
            assert len(d) > 20 and abs(np.median(d[:6])) < 2.0
    for k in (2, 3):  # the foot segments' headings agree
        dh = np.angle(np.exp(1j * (rot.heading_angle(turned.imu_ori[:, k])
                                   - rot.heading_angle(plain.imu_ori[:, k]))))
        assert np.degrees(np.median(np.abs(dh))) < 2.0
