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
    with pytest.raises(DeviceImportError, match="Meas has Acc; log /Meas/IMU6 or /Meas/IMU9"):
        read_movesense(_log(tmp_path, [_packet(0)], kind="Acc"))
    with pytest.raises(DeviceImportError, match=r"Meas.IMU6\[0\].Timestamp: -5 is not"):
        read_movesense(_log(tmp_path, [_packet(-5)]))
    capture = tmp_path / "capture.json"
    capture.write_text(json.dumps({"Body": _packet(0), "Uri": "1/Meas/IMU6/104"}) + "\n"
                       + json.dumps({"Body": _packet(40), "Uri": "1/Meas/ECG/125"}) + "\n")
    with pytest.raises(DeviceImportError, match=r"capture.json, line 2: Uri '1/Meas/ECG/125'"):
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
