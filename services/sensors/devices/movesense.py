"""Movesense IMU recordings (JSON), read and written.

Movesense sensors measure in packets: a notification of `/Meas/IMU6/{SampleRate}` (or `IMU9`,
with the magnetometer) holds `Timestamp` (uint32, milliseconds on the sensor's own clock, of
the packet's first sample) and the arrays `ArrayAcc` (m/s²), `ArrayGyro` (deg/s) and
`ArrayMagn` (µT) of `{"x", "y", "z"}` samples, as the sensor API (movesense-api meas/imu.yaml)
defines them. Two files carry them:

* the DataLogger's log, as the Logbook returns it in JSON (the Movesense mobile library, the
  showcase app): `{"Meas": {"IMU9": [packet, …]}}` (or `"IMU6"`);
* a capture of the notifications, one JSON object per line: `{"Body": packet, "Uri":
  "<serial>/Meas/IMU9/104", …}` or the bare packet.

A packet's samples are spread evenly from its timestamp to the next packet's (the last packet
at the median spacing), so the times follow the sensor's clock and not its nominal rate. The
accelerometer reads the specific force (gravity included), like every IMU here.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np

from services.sensors.devices.raw import GYRO_UNITS, DeviceImportError, ImuStream

KINDS = ("IMU9", "IMU6")
MS = 0.001


def _vectors(where: str, packet: dict[str, Any], key: str) -> np.ndarray:
    arr = packet.get(key)
    if not isinstance(arr, list) or not arr:
        raise DeviceImportError(f"{where}.{key}: missing or empty (a list of x, y, z samples)")
    out = np.empty((len(arr), 3))
    for i, v in enumerate(arr):
        for j, axis in enumerate("xyz"):
            x = v.get(axis) if isinstance(v, dict) else None
            if isinstance(x, bool) or not isinstance(x, (int, float)) or not np.isfinite(x):
                raise DeviceImportError(f"{where}.{key}[{i}].{axis}: {x!r} is not a finite "
                                        "number")
            out[i, j] = x
    return out


def _packets(path: Path) -> list[tuple[str, dict[str, Any]]]:
    """(where, packet) in file order, `where` naming the packet's line or JSON path."""
    text = path.read_text(errors="replace")
    try:
        doc = json.loads(text)
    except json.JSONDecodeError as e:
        first = next((ln for ln in text.splitlines() if ln.strip()), "")
        try:  # one notification per line
            json.loads(first)
        except json.JSONDecodeError:
            raise DeviceImportError(f"{path}, line {e.lineno}, column {e.colno}: not valid "
                                    f"JSON ({e.msg})") from None
        return _lines(path, text)
    if isinstance(doc, dict) and isinstance(doc.get("Meas"), dict):
        kind = next((k for k in KINDS if k in doc["Meas"]), None)
        if kind is None:
            raise DeviceImportError(f"{path}: Meas has {', '.join(doc['Meas']) or 'nothing'}; "
                                    "log /Meas/IMU6 or /Meas/IMU9 (accelerometer and gyroscope "
                                    "in one stream)")
        packets = doc["Meas"][kind]
        if not isinstance(packets, list):
            raise DeviceImportError(f"{path}: Meas.{kind} is not a list of packets")
        return [(f"{path}: Meas.{kind}[{k}]", p) for k, p in enumerate(packets)]
    return _lines(path, text)


def _lines(path: Path, text: str) -> list[tuple[str, dict[str, Any]]]:
    out = []
    for n, line in enumerate(text.splitlines(), start=1):
        if not line.strip():
            continue
        try:
            obj = json.loads(line)
        except json.JSONDecodeError as e:
            raise DeviceImportError(f"{path}, line {n}, column {e.colno}: not valid JSON "
                                    f"({e.msg})") from None
        body = obj.get("Body", obj) if isinstance(obj, dict) else None
        uri = str(obj.get("Uri", "")) if isinstance(obj, dict) else ""
        if not isinstance(body, dict) or "Timestamp" not in body:
            raise DeviceImportError(f"{path}, line {n}: not a Movesense IMU notification (no "
                                    "Timestamp)")
        if uri and not any(f"/Meas/{k}/" in uri for k in KINDS):
            raise DeviceImportError(f"{path}, line {n}: Uri {uri!r} is not /Meas/IMU6 or "
                                    "/Meas/IMU9")
        out.append((f"{path}, line {n}: Body", body))
    if not out:
        raise DeviceImportError(f"{path}: no Movesense IMU packets")
    return out


def read_movesense(path: str | Path) -> ImuStream:
    """One Movesense sensor's IMU stream (see the module docstring), in SI units."""
    path = Path(path)
    if not path.is_file():
        raise DeviceImportError(f"{path}: no such file")
    stamps, acc, gyro, mag = [], [], [], []
    for where, p in _packets(path):
        if not isinstance(p, dict):
            raise DeviceImportError(f"{where}: not a packet object")
        ts = p.get("Timestamp")
        if isinstance(ts, bool) or not isinstance(ts, int) or ts < 0:
            raise DeviceImportError(f"{where}.Timestamp: {ts!r} is not a millisecond count "
                                    "(uint32)")
        a, g = _vectors(where, p, "ArrayAcc"), _vectors(where, p, "ArrayGyro")
        if len(g) != len(a):
            raise DeviceImportError(f"{where}: {len(a)} ArrayAcc samples but {len(g)} "
                                    "ArrayGyro")
        if stamps and ts <= stamps[-1][0]:
            raise DeviceImportError(f"{where}.Timestamp: {ts} ms is not after the previous "
                                    f"packet's {stamps[-1][0]} ms")
        m = _vectors(where, p, "ArrayMagn") if "ArrayMagn" in p else None
        if m is not None and len(m) != len(a):
            raise DeviceImportError(f"{where}: {len(a)} ArrayAcc samples but {len(m)} "
                                    "ArrayMagn")
        if mag and (m is None) != (mag[-1] is None):
            raise DeviceImportError(f"{where}: ArrayMagn in some packets only")
        stamps.append((ts, len(a)))
        acc.append(a)
        gyro.append(g)
        mag.append(m)
    return ImuStream(time=_sample_times(stamps), acc=np.concatenate(acc),
                     gyro=np.concatenate(gyro) * GYRO_UNITS["deg/s"],
                     mag=None if mag[0] is None else np.concatenate(mag),
                     source=f"Movesense ({path.name})")


def _sample_times(stamps: list[tuple[int, int]]) -> np.ndarray:
    ts = np.array([s for s, _ in stamps], dtype=float) * MS
    n = np.array([k for _, k in stamps])
    step = np.diff(ts) / n[:-1]
    last = float(np.median(step)) if len(step) else 0.01
    step = np.append(step, last)
    return np.concatenate([t + np.arange(k) * d for t, k, d in zip(ts, n, step, strict=True)])


def write_movesense(s: ImuStream, path: str | Path, packet: int = 8) -> Path:
    """`s` as a Movesense DataLogger log in JSON: packets of `packet` samples, timestamps in
    whole milliseconds on the stream's clock (which must not be negative), IMU9 when the
    stream has a magnetometer, else IMU6."""
    if s.time[0] < 0:
        raise ValueError("Movesense timestamps count milliseconds from the sensor's start: "
                         "the stream's times must not be negative")
    path = Path(path)
    kind = "IMU9" if s.mag is not None else "IMU6"
    gyro = s.gyro / GYRO_UNITS["deg/s"]

    def vec(x: np.ndarray) -> list[dict[str, float]]:
        return [{a: float(f"{v:.7g}") for a, v in zip("xyz", row, strict=True)} for row in x]

    packets = []
    for i in range(0, len(s.time), packet):
        sl = slice(i, i + packet)
        p = {"Timestamp": int(round(s.time[i] / MS)), "ArrayAcc": vec(s.acc[sl]),
             "ArrayGyro": vec(gyro[sl])}
        if s.mag is not None:
            p["ArrayMagn"] = vec(s.mag[sl])
        packets.append(p)
    path.write_text(json.dumps({"Meas": {kind: packets}}))
    return path
