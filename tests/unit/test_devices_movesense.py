"""Movesense IMU recordings: two watches logged by Movesense sensors (the DataLogger's JSON,
or one notification per line) next to insoles in the generic layout, made from the project's
own synthetic motion, read back to the source streams and calibrate to the source session;
bad files are refused naming the file, line or field, and nothing is written."""

from __future__ import annotations

import json
from functools import cache

import numpy as np
import pytest
import yaml

from services.body import rotations as rot
from services.motion.activities import Stand, Walk
from services.motion.gait_params import GaitParams, Subject
from services.motion.procedural import generate
from services.sensors.devices import DeviceImportError, calibrate, import_device, read_generic
from services.sensors.devices.generic import write_generic
from services.sensors.devices.movesense import read_movesense, write_movesense
from services.sensors.devices.raw import ImuStream
from services.sensors.devices.simulate import simulate

WRISTS = ("left_wrist", "right_wrist")
BOOT_S = 30.0  # the sensors' clocks count from their start: no negative times


@cache
def _sim():
    m = generate([Stand(3.0), Walk(12, GaitParams(speed=1.2)), Stand(1.0)],
                 Subject(1.68, 64.0), 240.0)
    sim = simulate(m, np.random.default_rng(11), imu_rate=104.0)
    for loc in WRISTS:
        sim.raw.imus[loc].time = sim.raw.imus[loc].time + BOOT_S
    return sim


def _folder(tmp_path, lines: bool = False):
    """The recording: Movesense files for the wrists, the generic layout for the rest."""
    sim = _sim()
    raw = sim.raw
    wrists = {loc: raw.imus.pop(loc) for loc in WRISTS}
    try:
        folder = write_generic(raw, tmp_path / "rec", sim.rates)
    finally:
        raw.imus.update(wrists)
    man = yaml.safe_load((folder / "manifest.yaml").read_text())
    for loc, s in wrists.items():
        f = write_movesense(s, folder / f"{loc}.json")
        if lines:
            _as_lines(f)
        man["devices"].append({"file": f.name, "format": "movesense", "location": loc,
                               "rate_hz": 104})
    (folder / "manifest.yaml").write_text(yaml.safe_dump(man))
    return folder


def _as_lines(path):
    """The log rewritten as a notification capture: one {"Body", "Uri"} object per line."""
    packets = json.loads(path.read_text())["Meas"]["IMU6"]
    path.write_text("\n".join(json.dumps({"Body": p, "Uri": "210630000123/Meas/IMU6/104",
                                          "Method": "PUT"}) for p in packets) + "\n")


@pytest.mark.parametrize("lines", [False, True])
def test_movesense_files_read_back_to_the_source_streams(tmp_path, lines):
    back = read_generic(_folder(tmp_path, lines))
    for loc in WRISTS:
        src, got = _sim().raw.imus[loc], back.imus[loc]
        assert got.mag is None and got.source.startswith("Movesense")
        # timestamps in whole milliseconds per packet; values as float32 (7 digits)
        assert np.abs(got.time - src.time).max() < 0.6e-3
        np.testing.assert_allclose(got.acc, src.acc, rtol=1e-6, atol=1e-5)
        np.testing.assert_allclose(got.gyro, src.gyro, rtol=1e-6, atol=1e-6)
    assert back.devices["left_wrist"]["model"] == "Movesense (left_wrist.json)"


def test_a_movesense_recording_calibrates_to_the_source_session(tmp_path):
    want = calibrate(_sim().raw).session
    got = calibrate(read_generic(_folder(tmp_path))).session
    assert got.num_frames == want.num_frames
    assert np.degrees(rot.quat_geodesic(got.imu_ori, want.imu_ori)).max() < 0.2
    # the packets' whole-millisecond timestamps move the samples by up to 0.5 ms
    assert np.sqrt(((got.imu_acc - want.imu_acc) ** 2).mean()) < 0.02
    assert np.abs(got.insole_grf - want.insole_grf).max() < 0.01 * 64.0 * 9.81
    offset = got.meta.devices["left_wrist"]["calibration"]["clock_offset_s"]
    assert offset == pytest.approx(want.meta.devices["left_wrist"]["calibration"]
                                   ["clock_offset_s"], abs=1e-3)


def _packet(ts: int, n: int = 4) -> dict:
    v = [{"x": 0.1, "y": 0.2, "z": 9.8}] * n
    return {"Timestamp": ts, "ArrayAcc": v, "ArrayGyro": [{"x": 0, "y": 0, "z": 0}] * n}


def _log(tmp_path, packets, kind="IMU6"):
    p = tmp_path / "sensor.json"
    p.write_text(json.dumps({"Meas": {kind: packets}}))
    return p


def test_bad_movesense_files_name_the_line_or_field(tmp_path):
    p = tmp_path / "broken.json"
    p.write_text('{"Meas": {"IMU6": [\n  {"Timestamp": 10,\n   "ArrayAcc": [}]}}\n')
    with pytest.raises(DeviceImportError, match=r"broken.json, line 3, column 17: not valid"):
        read_movesense(p)
    bad = _packet(40)
    bad["ArrayGyro"] = [{"x": 0, "y": 0, "z": 0}, {"x": 0, "y": "fast", "z": 0}] * 2
    with pytest.raises(DeviceImportError, match=r"Meas.IMU6\[1\].ArrayGyro\[1\].y: 'fast'"):
        read_movesense(_log(tmp_path, [_packet(0), bad]))
    with pytest.raises(DeviceImportError, match=r"Meas.IMU6\[2\].Timestamp: 30 ms is not after"):
        read_movesense(_log(tmp_path, [_packet(0), _packet(40), _packet(30)]))
    short = _packet(40)
    short["ArrayGyro"] = short["ArrayGyro"][:3]
    with pytest.raises(DeviceImportError, match=r"IMU6\[1\]: 4 ArrayAcc samples but 3 Array"):
        read_movesense(_log(tmp_path, [_packet(0), short]))
    with pytest.raises(DeviceImportError, match=r"no /Meas/Gyro stream \(found Acc\)"):
        read_movesense(_log(tmp_path, [_packet(0)], kind="Acc"))
    with pytest.raises(DeviceImportError, match="Meas has ECG; log /Meas/IMU6 or /Meas/IMU9, or"):
        read_movesense(_log(tmp_path, [_packet(0)], kind="ECG"))
    with pytest.raises(DeviceImportError, match=r"Meas.IMU6\[0\].Timestamp: -5 is not"):
        read_movesense(_log(tmp_path, [_packet(-5)]))
    with pytest.raises(DeviceImportError, match=r"Meas.IMU6: no packets"):
        read_movesense(_log(tmp_path, []))
    capture = tmp_path / "capture.json"
    capture.write_text(json.dumps({"Body": _packet(0), "Uri": "1/Meas/IMU6/104"}) + "\n"
                       + json.dumps({"Body": _packet(40), "Uri": "1/Meas/ECG/125"}) + "\n")
    with pytest.raises(DeviceImportError, match=r"line 2: Uri '1/Meas/ECG/125' is not"):
        read_movesense(capture)
    capture.write_text(json.dumps({"Body": _packet(0), "Uri": "2106300123/Meas/IMU6/104"})
                       + "\n" + json.dumps({"Body": _packet(40),
                                            "Uri": "2106300999/Meas/IMU6/104"}) + "\n")
    with pytest.raises(DeviceImportError, match=r"line 2: Uri '2106300999/Meas/IMU6/104' is "
                       r"from sensor '2106300999', line 1 from '2106300123'"):
        read_movesense(capture)
    capture.write_text(json.dumps({"Body": _packet(0)}) + "\n{\"Body\": oops}\n")
    with pytest.raises(DeviceImportError, match=r"capture.json, line 2, column 10"):
        read_movesense(capture)


def test_a_bad_movesense_file_in_a_recording_writes_nothing(tmp_path):
    folder = _folder(tmp_path)
    log = json.loads((folder / "right_wrist.json").read_text())
    del log["Meas"]["IMU6"][7]["ArrayAcc"][2]["z"]
    (folder / "right_wrist.json").write_text(json.dumps(log))
    out = tmp_path / "s.npz"
    with pytest.raises(DeviceImportError, match=r"right_wrist.json: Meas.IMU6\[7\]"
                                                r".ArrayAcc\[2\].z: None"):
        import_device(folder, out)
    assert not out.exists()
    man = yaml.safe_load((folder / "manifest.yaml").read_text())
    man["devices"][-1]["location"] = "chest"
    (folder / "manifest.yaml").write_text(yaml.safe_dump(man))
    with pytest.raises(DeviceImportError, match="a Movesense sensor needs a location"):
        read_generic(folder)


def _separate(tmp_path, gyro_rate: float = 104.0, gyro_shift_s: float = 0.0, lines=False):
    """The left wrist as separate Acc and Gyro subscriptions: the gyroscope at `gyro_rate`,
    its samples `gyro_shift_s` later on the sensor's clock (the source resampled there)."""
    src = _sim().raw.imus["left_wrist"]
    t = np.arange(src.time[0] + gyro_shift_s, src.time[-1], 1.0 / gyro_rate)
    gyro = np.stack([np.interp(t, src.time, src.gyro[:, j]) for j in range(3)], 1)
    acc_log = json.loads(write_movesense(src, tmp_path / "a.json", separate=True).read_text())
    gyro_log = json.loads(write_movesense(ImuStream(t, np.zeros_like(gyro), gyro),
                                          tmp_path / "g.json", separate=True).read_text())
    path = tmp_path / "left_wrist.json"
    if not lines:
        path.write_text(json.dumps({"Meas": {"Acc": acc_log["Meas"]["Acc"],
                                             "Gyro": gyro_log["Meas"]["Gyro"]}}))
        return path
    rows = [(p["Timestamp"], "Acc", 104, p) for p in acc_log["Meas"]["Acc"]] + [
        (p["Timestamp"], "Gyro", round(gyro_rate), p) for p in gyro_log["Meas"]["Gyro"]]
    path.write_text("\n".join(json.dumps({"Body": p, "Uri": f"2106300123/Meas/{k}/{r}"})
                              for _, k, r, p in sorted(rows, key=lambda x: x[0])) + "\n")
    return path


@pytest.mark.parametrize(("rate", "shift", "lines"), [(104.0, 0.0, False), (52.0, 0.007, True),
                                                      (208.0, 0.003, False)])
def test_separate_acc_and_gyro_streams_merge_onto_one_time_base(tmp_path, rate, shift, lines):
    src = _sim().raw.imus["left_wrist"]
    got = read_movesense(_separate(tmp_path, rate, shift, lines))
    # the accelerometer's own times, cut to the span the gyroscope covers too
    full = read_movesense(write_movesense(src, tmp_path / "imu6.json")).time
    i0 = int(np.searchsorted(full, got.time[0]))
    keep = np.zeros(len(full), bool)
    keep[i0:i0 + len(got.time)] = True
    np.testing.assert_array_equal(got.time, full[keep])
    assert keep.mean() > 0.99
    np.testing.assert_allclose(got.acc, src.acc[keep], rtol=1e-6, atol=1e-5)
    # the gyroscope interpolated from its own samples: exact at the same rate and phase
    err = np.sqrt(((got.gyro - src.gyro[keep]) ** 2).mean()) / np.sqrt((src.gyro ** 2).mean())
    assert err < (1e-4 if rate == 104.0 and not shift else 0.05)


def test_a_separate_stream_recording_calibrates_like_the_imu6_one(tmp_path):
    folder = _folder(tmp_path)
    want = calibrate(read_generic(folder)).session
    _separate(tmp_path / "rec", 52.0, 0.004)  # replaces left_wrist.json
    got = calibrate(read_generic(folder)).session
    n = min(got.num_frames, want.num_frames)
    assert abs(got.num_frames - want.num_frames) <= 1
    err = np.degrees(rot.quat_geodesic(got.imu_ori[:n, 0], want.imu_ori[:n, 0]))
    assert err.mean() < 0.1 and err.max() < 0.5  # measured 0.017° / 0.15°


def test_bad_separate_streams_are_refused_naming_what_is_wrong(tmp_path):
    p = _separate(tmp_path, 52.0, 0.0, lines=True)
    text = p.read_text().replace("/Meas/Gyro/52", "/Meas/Gyro/104")
    p.write_text(text)
    with pytest.raises(DeviceImportError, match=r"left_wrist.json, line 2: Uri: nominal 104 Hz "
                                                r"but the timestamps give 52.0 Hz"):
        read_movesense(p)
    late = [_packet(2000 + 40 * k) for k in range(10)]
    for q in late:
        q["ArrayGyro"] = q.pop("ArrayAcc")
    log = tmp_path / "late.json"
    log.write_text(json.dumps({"Meas": {"Acc": [_packet(40 * k) for k in range(10)],
                                        "Gyro": late}}))
    with pytest.raises(DeviceImportError, match=r"late.json: the streams do not overlap \(Acc "
                                                r"0.000–0.390 s, Gyro 2.000–2.390 s"):
        read_movesense(log)
    log.write_text(json.dumps({"Meas": {"IMU6": [_packet(0)], "Gyro": late}}))
    with pytest.raises(DeviceImportError, match="both IMU6 and Gyro streams; give one"):
        read_movesense(log)
    bad = json.loads(_separate(tmp_path, 104.0).read_text())
    bad["Meas"]["Gyro"][3]["ArrayGyro"][1]["x"] = "NaN"
    p.write_text(json.dumps(bad))
    with pytest.raises(DeviceImportError, match=r"Meas.Gyro\[3\].ArrayGyro\[1\].x: 'NaN'"):
        read_movesense(p)


def test_a_magnetometer_stream_is_merged_too(tmp_path):
    def packets(key: str, n: int, f) -> list[dict]:
        # 10 packets of n samples, 40 ms apart: value x = f(sample time in s)
        return [{"Timestamp": 40 * k, key: [{"x": f(0.04 * k + 0.04 * i / n), "y": 0.0,
                                             "z": 1.0} for i in range(n)]} for k in range(10)]

    log = tmp_path / "imu9.json"
    log.write_text(json.dumps({"Meas": {"Acc": packets("ArrayAcc", 4, lambda t: 9.8),
                                        "Gyro": packets("ArrayGyro", 8, lambda t: 100 * t),
                                        "Magn": packets("ArrayMagn", 2, lambda t: 50 * t)}}))
    got = read_movesense(log)
    assert got.time[0] == 0.0 and got.time[-1] == pytest.approx(0.38)  # Magn ends at 0.38 s
    np.testing.assert_allclose(got.mag[:, 0], 50 * got.time, atol=1e-9)
    np.testing.assert_allclose(got.gyro[:, 0], np.radians(100 * got.time), atol=1e-9)
    assert (got.acc[:, 0] == 9.8).all()
    magn_only = json.loads(log.read_text())
    del magn_only["Meas"]["Acc"]
    log.write_text(json.dumps(magn_only))
    with pytest.raises(DeviceImportError, match=r"no /Meas/Acc stream \(found Gyro, Magn\)"):
        read_movesense(log)
