"""Raw device sessions: synthetic recordings of the project's own motion (random mount
rotations up to 180°, clock offsets up to 2 s, 100 ppm drift, an unknown insole gain), written
in the generic CSV layout and read back, calibrate to the format-v1 session of the same motion:
KinematicsNet scores them within 10 % of it (joint positions, rotations, key-joint
velocities); bad recordings are refused by name, and nothing is written."""

from __future__ import annotations

from functools import cache

import numpy as np
import pytest
import typer
from typer.testing import CliRunner

from services import signals
from services.body import rotations as rot
from services.cli.analysis import register
from services.kinematics.evaluate import score_session
from services.kinematics.infer import shipped_model
from services.motion.activities import Stand, Walk
from services.motion.clip import Motion
from services.motion.gait_params import GaitParams, Subject
from services.motion.procedural import generate
from services.sensors import synth
from services.sensors.devices import (
    DeviceImportError,
    calibrate,
    read_generic,
    write_generic,
)
from services.sensors.devices import align as al
from services.sensors.devices.simulate import simulate
from services.sensors.format import load_and_validate

FPS_MOTION = 240.0
SCORES = ("lp_mpjpe_mm", "fp_mpjpe_mm", "mpjre_deg", "kv_err_mps", "drift_10s_m")


@cache
def _walk(seed: int, stand_s: float = 3.0, end_s: float = 1.0):
    rng = np.random.default_rng(seed)
    yaw = float(rng.uniform(-3, 3))
    prog = [Stand(stand_s), Walk(16, GaitParams(speed=float(rng.uniform(1.0, 1.4)))),
            Stand(end_s)]
    subject = Subject(float(rng.uniform(1.55, 1.9)), float(rng.uniform(55, 90)))
    return generate(prog, subject, FPS_MOTION, heading=yaw), yaw, rng


def _truth_session(m: Motion, yaw: float, t0: float, n: int):
    """The format-v1 session of m at times t0 + k/60, in the calibrated world (walking
    direction +x)."""
    times = t0 + np.arange(n) / 60.0
    f = times * m.fps
    i0 = np.clip(np.floor(f).astype(int), 0, m.num_frames - 2)
    w = f - i0
    root = m.root_pos[i0] * (1 - w)[:, None] + m.root_pos[i0 + 1] * w[:, None]
    local = rot.quat_normalize(rot.quat_slerp(m.local_quat[i0], m.local_quat[i0 + 1],
                                              w[:, None]))
    hq = np.broadcast_to(rot.quat_about_z(np.array(-yaw)), (n, 4))
    local[:, 0] = rot.quat_mul(hq, local[:, 0])
    m60 = Motion(fps=60.0, root_pos=rot.quat_apply(hq, root), local_quat=local,
                 height_m=m.height_m, mass_kg=m.mass_kg, labels=[])
    return synth.motion_to_session(m60, None, np.random.default_rng(0))


CALIBRATED_RATIO = 1.10  # a calibrated raw recording's KinematicsNet error / the v1 session's


@pytest.fixture(scope="module")
def model():
    return shipped_model()


def test_generic_layout_round_trip(tmp_path):
    m, _, rng = _walk(0)
    sim = simulate(m, rng)
    folder = write_generic(sim.raw, tmp_path / "rec", sim.rates)
    back = read_generic(folder)
    for loc, s in sim.raw.imus.items():
        np.testing.assert_allclose(back.imus[loc].acc, s.acc, rtol=1e-8, atol=1e-9)
        np.testing.assert_allclose(back.imus[loc].time, s.time, rtol=1e-8)
    for side, s in sim.raw.insoles.items():
        np.testing.assert_allclose(back.insoles[side].pressure, s.pressure, rtol=1e-8,
                                   atol=1e-9)
        np.testing.assert_allclose(back.insoles[side].imu.gyro, s.imu.gyro, rtol=1e-8,
                                   atol=1e-9)
    a, b = calibrate(sim.raw).session, calibrate(back).session
    assert np.abs(a.imu_ori - b.imu_ori).max() < 1e-4
    assert np.abs(a.insole_grf - b.insole_grf).max() < 1e-3


@pytest.mark.parametrize("seed", [0, 1, 3])
def test_calibrated_back_to_the_v1_session(seed, model):
    m, yaw, rng = _walk(seed)
    sim = simulate(m, rng)
    cal = calibrate(sim.raw)
    s = cal.session
    v1 = _truth_session(m, yaw, cal.t0, s.num_frames)
    # the clocks: offsets to a few milliseconds
    for dev, off in sim.offsets.items():
        got = s.meta.devices[dev if dev in ("left_wrist", "right_wrist") else
                             dev.split("_")[0]]["calibration"]["clock_offset_s"]
        assert abs(got - off) < 0.004, dev
    err = np.degrees(rot.quat_geodesic(s.imu_ori, v1.imu_ori))
    assert err.mean() < 1.0 and np.percentile(err, 95) < 3.0
    bw = m.mass_kg * 9.81
    assert np.sqrt(((s.insole_grf - v1.insole_grf) ** 2).mean()) < 0.05 * bw
    q = cal.quality
    assert q["left"]["scale"] == pytest.approx(1.0 / sim.gain, rel=0.01)
    assert 0.85 < q["right"]["body_weight_ratio_single_support"] < 1.1
    assert all(q[k]["gravity_axis_deg"] < 1.0 for k in ("left_wrist", "right_wrist", "left_foot",
                                                         "right_foot"))
    s.truth = v1.truth
    got, want = score_session(s, model), score_session(v1, model)
    for k in SCORES:
        assert got[k] <= CALIBRATED_RATIO * want[k], (k, got[k], want[k])


def test_filter_orientations_are_at_their_timestamps():
    """A forearm-like swing (±2.5 rad/s, 1 Hz) sampled at 100 Hz: the filter's orientation at
    each sample is the true one at its timestamp, not half a sample ahead (0.7° here)."""
    from services.sensors.devices.calibrate import _orientation
    from services.sensors.devices.raw import ImuStream

    t = np.arange(0.0, 20.0, 0.01)
    w, amp = 2 * np.pi, 2.5
    angle = amp / w * (1 - np.cos(w * t))  # about x, from the identity
    q = rot.axis_angle_to_quat(np.stack([angle, 0 * t, 0 * t], 1))
    gyro = np.stack([amp * np.sin(w * t), 0 * t, 0 * t], 1)
    acc = rot.quat_apply(rot.quat_conj(q), np.broadcast_to([0.0, 0.0, 9.81], (len(t), 3)))
    got = _orientation(ImuStream(time=t, acc=acc, gyro=gyro, source="swing"))
    err = np.degrees(rot.quat_geodesic(got, q))[len(t) // 2:]  # after the filter settles
    assert err.max() < 0.2, err.max()


def test_the_acceleration_band_is_the_training_datas_at_any_device_rate():
    """align.band is the 60 Hz second difference over ±4 frames (sinc² low-pass) of the
    motion, whatever rate or jittered timestamps the device samples it at: for sin(ωt)
    that is sin(ωt)·sinc²(ωh/2), h the ±4 frames."""
    h = signals.acc_stride(60.0) / 60.0
    t = np.arange(60, 540) / 60.0
    for f_hz in (0.5, 2.0, 5.0):
        w = 2 * np.pi * f_hz
        want = np.sin(w * t) * np.sinc(w * h / (2 * np.pi)) ** 2
        for rate in (50.0, 100.0, 400.0):
            rng = np.random.default_rng(int(rate))
            ts = np.sort(np.arange(0, 10, 1 / rate) + rng.uniform(0, 0.2 / rate, int(10 * rate)))
            got = al.band(ts, np.sin(w * ts)[:, None], t)[:, 0]
            # linear interpolation between the samples is the only error
            assert np.abs(got - want).max() < 0.15 * (w / rate) ** 2, (f_hz, rate)


def test_sync_events_a_minute_apart_give_the_drift():
    m = generate([Stand(66.0)], Subject(1.7, 70.0), 120.0)
    sim = simulate(m, np.random.default_rng(7), taps=(1.0, 64.0))
    imus = {"left_wrist": sim.raw.imus["left_wrist"], "right_wrist": sim.raw.imus["right_wrist"],
            **{f"{k}_insole": s.imu for k, s in sim.raw.insoles.items()}}
    clocks = al.align(sim.raw, {d: (s.time, s.acc, s.gyro) for d, s in imus.items()})
    for d, c in clocks.items():
        assert c.method == "2 sync events"
        assert abs(c.drift - sim.drifts[d]) < 40e-6, d
        assert abs(c.offset_s - sim.offsets[d]) < 0.004, d
    short = simulate(m, np.random.default_rng(7), taps=(1.0, 30.0))
    clocks = al.align(short.raw, {d: (s.time, s.acc, s.gyro) for d, s in
                                  {"left_insole": short.raw.insoles["left"].imu,
                                   "right_wrist": short.raw.imus["right_wrist"]}.items()})
    assert clocks["right_wrist"].drift == 0.0 and clocks["right_wrist"].method == \
        "2 sync events"


def test_shared_clock_needs_no_sync_event():
    m, _, rng = _walk(4)
    sim = simulate(m, rng, max_offset_s=0.0, max_drift=0.0, taps=())
    with pytest.raises(DeviceImportError, match="no sync event"):
        calibrate(sim.raw)
    sim.raw.shared_clock = True
    cal = calibrate(sim.raw)
    assert cal.session.meta.devices["left_wrist"]["calibration"]["clock_method"] == \
        "timestamps"


def test_refusals_name_what_is_missing(tmp_path):
    m, _, rng = _walk(5)
    sim = simulate(m, rng)
    raw = sim.raw
    wrist = raw.imus.pop("right_wrist")
    with pytest.raises(DeviceImportError, match="no device for right_wrist"):
        calibrate(raw)
    raw.imus["right_wrist"] = wrist
    walking = generate([Walk(16, GaitParams(speed=1.2))], Subject(1.7, 70.0), FPS_MOTION)
    with pytest.raises(DeviceImportError, match="no still standing period"):
        calibrate(_shared(simulate(walking, np.random.default_rng(1), taps=())).raw)
    standing = generate([Stand(6.0)], Subject(1.7, 70.0), FPS_MOTION)
    with pytest.raises(DeviceImportError, match="no walking after the still period"):
        calibrate(_shared(simulate(standing, np.random.default_rng(1), taps=())).raw)
    folder = write_generic(raw, tmp_path / "rec", sim.rates)
    (folder / "left_wrist.csv").write_text("time,acc_x\n0,1\n")
    with pytest.raises(DeviceImportError, match="left_wrist.csv: missing columns acc_y"):
        read_generic(folder)
    app = typer.Typer()
    register(app)
    out = tmp_path / "s.npz"
    r = CliRunner().invoke(app, ["import", "device", str(folder), "--out", str(out)])
    assert r.exit_code == 2 and "missing columns" in r.output and not out.exists()


def _shared(sim):
    sim.raw.shared_clock = True
    return sim


def test_import_device_command(tmp_path):
    m, _, rng = _walk(0)
    sim = simulate(m, rng)
    folder = write_generic(sim.raw, tmp_path / "rec", sim.rates)
    app = typer.Typer()
    register(app)
    out = tmp_path / "s.npz"
    r = CliRunner().invoke(app, ["import", "device", str(folder), "--out", str(out)])
    assert r.exit_code == 0, r.output
    assert load_and_validate(out) == []
    assert "left_foot: gravity_axis_deg" in r.output and "body_weight_ratio" in r.output


def test_moticon_opengo_export_in_the_manifest(tmp_path, model):
    """Two watches in the generic layout and both insoles in one Moticon OpenGo text export
    (16 cells, total force, CoP normalised to the insole, its IMU in g and deg/s)."""
    import yaml

    from services.sensors.devices.moticon import read_moticon, write_moticon
    from services.sensors.synth import foot_length

    m, yaw, rng = _walk(0)
    sim = simulate(m, rng, grid=(8, 2))
    length = foot_length(m.skeleton)
    raw = sim.raw
    insoles, raw.insoles = raw.insoles, {}
    folder = write_generic(raw, tmp_path / "rec", sim.rates)
    off, drift = sim.offsets["right_insole"], sim.drifts["right_insole"]
    write_moticon(insoles["left"], insoles["right"], lambda t: (t - off) / (1 + drift),
                  folder / "opengo.txt", length)
    man = yaml.safe_load((folder / "manifest.yaml").read_text())
    man["devices"].append({"file": "opengo.txt", "format": "moticon"})
    man["subject"]["foot_length_m"] = length
    (folder / "manifest.yaml").write_text(yaml.safe_dump(man))
    both = read_moticon(folder / "opengo.txt", length)
    np.testing.assert_allclose(both["left"].imu.acc, insoles["left"].imu.acc, atol=1e-4)
    cal = calibrate(read_generic(folder))
    s = cal.session
    v1 = _truth_session(m, yaw, cal.t0, s.num_frames)
    bw = m.mass_kg * 9.81
    assert np.sqrt(((s.insole_grf - v1.insole_grf) ** 2).mean()) < 0.05 * bw
    on = v1.insole_contact > 0.5
    assert np.abs(s.insole_cop - v1.insole_cop)[on].mean() < 0.02
    s.truth = v1.truth
    got, want = score_session(s, model), score_session(v1, model)
    assert got["fp_mpjpe_mm"] <= CALIBRATED_RATIO * want["fp_mpjpe_mm"]
    text = (folder / "opengo.txt").read_text().splitlines()
    cells = text[-1].split("\t")
    cells[1] = "n/a"
    text[-1] = "\t".join(cells)
    (folder / "opengo.txt").write_text("\n".join(text) + "\n")
    with pytest.raises(DeviceImportError, match=rf"opengo.txt, line {len(text)}, column "
                                                r"'left pressure 1': 'n/a' is not a number"):
        read_generic(folder)
    (folder / "opengo.txt").write_text("time\t1\n")
    with pytest.raises(DeviceImportError, match="not an OpenGo text export"):
        read_generic(folder)


def test_standing_pose_is_the_training_datas():
    """The calibration's standing pose is the procedural standing the networks learnt on."""
    from services.sensors.devices.calibrate import STANDING

    for yaw in (0.0, 1.1):
        m = generate([Stand(1.0)], Subject(1.6, 60.0), 60.0, heading=yaw)
        _, glob = m.global_pose()
        face = np.broadcast_to(rot.quat_about_z(np.array(-yaw)), (4,))
        for loc, j in (("left_wrist", 18), ("right_wrist", 19), ("left_foot", 7),
                       ("right_foot", 8)):
            got = rot.quat_mul(face, glob[30, j])
            assert np.degrees(rot.quat_geodesic(got, np.array(STANDING[loc]))) < 0.05, loc


def test_a_zipped_recording_calibrates_and_a_bad_one_is_refused(tmp_path):
    import zipfile

    from services.sensors.devices.archive import calibrate_archive

    m, _, rng = _walk(0)
    sim = simulate(m, rng)
    folder = write_generic(sim.raw, tmp_path / "rec", sim.rates)
    archive = tmp_path / "rec.zip"
    with zipfile.ZipFile(archive, "w") as z:
        for f in folder.iterdir():
            z.write(f, f"walk/{f.name}")
    out = tmp_path / "s.npz"
    cal = calibrate_archive(archive, out)
    assert load_and_validate(out) == [] and cal.session.num_frames > 600
    app = typer.Typer()
    register(app)
    by_cli = tmp_path / "cli.npz"
    r = CliRunner().invoke(app, ["import", "device", str(archive), "--out", str(by_cli)])
    assert r.exit_code == 0, r.output
    assert load_and_validate(by_cli) == [] and "left: scale" in r.output
    evil = tmp_path / "evil.zip"
    with zipfile.ZipFile(evil, "w") as z:
        z.writestr("../manifest.yaml", "devices: []\n")
    with pytest.raises(DeviceImportError, match="leaves the archive"):
        calibrate_archive(evil, tmp_path / "x.npz")
    many = tmp_path / "many.zip"
    with zipfile.ZipFile(many, "w") as z:
        for k in range(300):
            z.writestr(f"walk/f{k}.csv", "")
    with pytest.raises(DeviceImportError, match="holds 300 files; a recording has at most 256"):
        calibrate_archive(many, tmp_path / "x.npz")
    (tmp_path / "junk.zip").write_bytes(b"PK not really")
    with pytest.raises(DeviceImportError, match="not a readable .zip"):
        calibrate_archive(tmp_path / "junk.zip", tmp_path / "x.npz")
    assert not (tmp_path / "x.npz").exists()


def test_manifest_mistakes_are_refused_naming_the_field(tmp_path):
    """A manifest's non-numeric subject or rate, a device given twice, a file outside the
    recording's folder and a cell that is not a number are refused by file, field or line."""
    import shutil

    import yaml

    m, _, rng = _walk(0)
    sim = simulate(m, rng)
    base = write_generic(sim.raw, tmp_path / "base", sim.rates)
    (tmp_path / "secret.csv").write_text("time,acc_x\n0,1\n")

    def refused(edit, match: str, k: list[int] = [0]) -> None:  # noqa: B006 (a counter)
        k[0] += 1
        folder = shutil.copytree(base, tmp_path / f"case{k[0]}")
        man = yaml.safe_load((folder / "manifest.yaml").read_text())
        edit(man, folder)
        (folder / "manifest.yaml").write_text(yaml.safe_dump(man))
        with pytest.raises(DeviceImportError, match=match):
            read_generic(folder)

    refused(lambda man, _: man["subject"].update(mass_kg="heavy"),
            r"subject: mass_kg 'heavy' is not a number")
    refused(lambda man, _: man["devices"][0].update(rate_hz="fast"),
            r"left_wrist.csv: rate_hz 'fast' is not a number")
    refused(lambda man, _: man["devices"].append(dict(man["devices"][0])),
            r"devices\[4\]: left_wrist is already given by devices\[0\]")
    refused(lambda man, _: man["devices"].append({"file": "x.txt", "format": "moticon"}),
            r"devices\[4\]: left_insole is already given by devices\[2\]")
    refused(lambda man, _: man["devices"][1].update(file="../secret.csv"),
            r"devices\[1\]: file '../secret.csv' must be inside the recording's folder")
    refused(lambda man, _: man["devices"][2].update(cells=str(tmp_path / "secret.csv")),
            r"cells: file .* must be inside the recording's folder")

    def bad_cell(man, folder):
        p = folder / "right_wrist.csv"
        lines = p.read_text().splitlines()
        cells = lines[4].split(",")
        cells[3] = "1,5".replace(",", ";")
        lines[4] = ",".join(cells)
        p.write_text("\n".join(lines) + "\n")

    refused(bad_cell, r"right_wrist.csv, line 5, column acc_z: '1;5' is not a number")
    assert read_generic(base).mass_kg == pytest.approx(sim.raw.mass_kg)
