"""Movesense IMU recordings (JSON), read and written.

Movesense sensors measure in packets, as the sensor API (movesense-api `meas/*.yaml`) defines
them; every packet holds `Timestamp` (uint32, milliseconds on the sensor's own clock, of the
packet's first sample) and arrays of `{"x", "y", "z"}` samples:

* `/Meas/IMU6/{SampleRate}` (or `IMU9`, with the magnetometer): `ArrayAcc` (m/s²),
  `ArrayGyro` (deg/s) and `ArrayMagn` (µT) in one packet;
* or one subscription per sensor, each on its own packets: `/Meas/Acc/{SampleRate}`
  (`ArrayAcc`), `/Meas/Gyro/{SampleRate}` (`ArrayGyro`), optionally `/Meas/Magn/{SampleRate}`
  (`ArrayMagn`). These are merged onto the accelerometer's sample times (the sensor's one
  clock): the others are interpolated linearly, over the span all of them cover.

Two files carry them:

* the DataLogger's log, as the Logbook returns it in JSON (the Movesense mobile library, the
  showcase app): `{"Meas": {"IMU9": [packet, …]}}` (or `"IMU6"`, or `"Acc"` and `"Gyro"` with
  an optional `"Magn"`);
* a capture of the notifications, one JSON object per line: `{"Body": packet, "Uri":
  "<serial>/Meas/IMU9/104", …}` (the kind and rate from the Uri) or the bare IMU packet; one
  file is one sensor, so Uris of two serials in it are refused.

A packet's samples are spread evenly from its timestamp to the next packet's (the last packet
at the median spacing), so the times follow the sensor's clock and not its nominal rate; a
rate in the Uri that the timestamps contradict by more than RATE_TOLERANCE is refused. The
accelerometer reads the specific force (gravity included), like every IMU here.
"""

from __future__ import annotations

import json
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from services.sensors.devices.raw import GYRO_UNITS, DeviceImportError, ImuStream

KINDS = ("IMU9", "IMU6")
SEPARATE = {"Acc": "ArrayAcc", "Gyro": "ArrayGyro", "Magn": "ArrayMagn"}
MS = 0.001
RATE_TOLERANCE = 0.1  # measured vs the Uri's nominal rate
MIN_OVERLAP = 0.5  # share of the accelerometer's span the other streams must cover
_URI = re.compile(r"/Meas/(IMU6|IMU9|Acc|Gyro|Magn)/(\d+)(?:/|$)")


@dataclass
class _Stream:
    """One subscription's packets: (where, packet) in file order, and the Uri's rate."""

    packets: list[tuple[str, Any]] = field(default_factory=list)
    rate_hz: float | None = None
    rate_where: str = ""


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


def _streams(path: Path) -> dict[str, _Stream]:
    """The file's streams by kind (IMU6/IMU9, or Acc/Gyro/Magn)."""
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
    if not (isinstance(doc, dict) and isinstance(doc.get("Meas"), dict)):
        return _lines(path, text)
    meas = doc["Meas"]
    kinds = [k for k in (*KINDS, *SEPARATE) if k in meas]
    if not kinds:
        raise DeviceImportError(f"{path}: Meas has {', '.join(meas) or 'nothing'}; log "
                                "/Meas/IMU6 or /Meas/IMU9, or /Meas/Acc and /Meas/Gyro")
    out = {}
    for kind in kinds:
        if not isinstance(meas[kind], list):
            raise DeviceImportError(f"{path}: Meas.{kind} is not a list of packets")
        out[kind] = _Stream([(f"{path}: Meas.{kind}[{k}]", p)
                             for k, p in enumerate(meas[kind])])
    return out


def _lines(path: Path, text: str) -> dict[str, _Stream]:
    out: dict[str, _Stream] = {}
    sensor: tuple[str, int] | None = None  # the first Uri's serial and its line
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
        m = _URI.search(uri) if uri else None
        if uri and m is None:
            raise DeviceImportError(f"{path}, line {n}: Uri {uri!r} is not /Meas/IMU6, "
                                    "/Meas/IMU9, /Meas/Acc, /Meas/Gyro or /Meas/Magn with "
                                    "its sample rate")
        if m:  # one file is one sensor's recording: Uris of two serials are two sensors
            serial = uri[: m.start()].strip("/")
            if sensor is None:
                sensor = (serial, n)
            elif serial != sensor[0]:
                raise DeviceImportError(
                    f"{path}, line {n}: Uri {uri!r} is from sensor {serial!r}, line "
                    f"{sensor[1]} from {sensor[0]!r}; give each sensor's capture its own file")
        kind = m.group(1) if m else ("IMU9" if "ArrayMagn" in body else "IMU6")
        s = out.setdefault(kind, _Stream())
        if m and s.rate_hz is None:
            s.rate_hz, s.rate_where = float(m.group(2)), f"{path}, line {n}: Uri"
        s.packets.append((f"{path}, line {n}: Body", body))
    if not out:
        raise DeviceImportError(f"{path}: no Movesense IMU packets")
    return out


def _read(stream: _Stream, keys: tuple[str, ...], where: str
          ) -> tuple[np.ndarray, list[np.ndarray]]:
    """A stream's sample times (s) and its arrays `keys` (an optional ArrayMagn last);
    `where` names the stream in errors."""
    if not stream.packets:
        raise DeviceImportError(f"{where}: no packets")
    stamps: list[tuple[int, int]] = []
    arrays: list[list[np.ndarray | None]] = [[] for _ in keys]
    for where, p in stream.packets:
        if not isinstance(p, dict):
            raise DeviceImportError(f"{where}: not a packet object")
        ts = p.get("Timestamp")
        if isinstance(ts, bool) or not isinstance(ts, int) or ts < 0:
            raise DeviceImportError(f"{where}.Timestamp: {ts!r} is not a millisecond count "
                                    "(uint32)")
        if stamps and ts <= stamps[-1][0]:
            raise DeviceImportError(f"{where}.Timestamp: {ts} ms is not after the previous "
                                    f"packet's {stamps[-1][0]} ms")
        vals = [None if k == "ArrayMagn" and k not in p and len(keys) > 1
                else _vectors(where, p, k) for k in keys]
        n = len(vals[0])
        for k, v in zip(keys, vals, strict=True):
            if v is not None and len(v) != n:
                raise DeviceImportError(f"{where}: {n} {keys[0]} samples but {len(v)} {k}")
        if arrays[-1] and (vals[-1] is None) != (arrays[-1][-1] is None):
            raise DeviceImportError(f"{where}: ArrayMagn in some packets only")
        stamps.append((ts, n))
        for acc, v in zip(arrays, vals, strict=True):
            acc.append(v)
    t = _sample_times(stamps)
    _check_rate(stream, t)
    return t, [np.concatenate(a) if a[0] is not None else None for a in arrays]


def _check_rate(stream: _Stream, t: np.ndarray) -> None:
    if stream.rate_hz is None or len(t) < 2:
        return
    measured = (len(t) - 1) / (t[-1] - t[0])
    if abs(measured / stream.rate_hz - 1.0) > RATE_TOLERANCE:
        raise DeviceImportError(f"{stream.rate_where}: nominal {stream.rate_hz:g} Hz but the "
                                f"timestamps give {measured:.1f} Hz")


def read_movesense(path: str | Path) -> ImuStream:
    """One Movesense sensor's IMU stream (see the module docstring), in SI units."""
    path = Path(path)
    if not path.is_file():
        raise DeviceImportError(f"{path}: no such file")
    streams = _streams(path)
    kind = next((k for k in KINDS if k in streams), None)
    if kind is not None:
        if len(streams) > 1:
            raise DeviceImportError(f"{path}: both {kind} and {', '.join(set(streams) - {kind})}"
                                    " streams; give one sensor's IMU once")
        t, (acc, gyro, mag) = _read(streams[kind], ("ArrayAcc", "ArrayGyro", "ArrayMagn"),
                                   f"{path}: Meas.{kind}")
    else:
        t, acc, gyro, mag = _merge(path, streams)
    return ImuStream(time=t, acc=acc, gyro=gyro * GYRO_UNITS["deg/s"], mag=mag,
                     source=f"Movesense ({path.name})")


def _merge(path: Path, streams: dict[str, _Stream]
           ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray | None]:
    """Separate Acc / Gyro (/ Magn) streams on the accelerometer's sample times."""
    missing = [k for k in ("Acc", "Gyro") if k not in streams]
    if missing:
        raise DeviceImportError(f"{path}: no /Meas/{missing[0]} stream (found "
                                f"{', '.join(streams)}); an IMU needs /Meas/Acc and /Meas/Gyro")
    read = {k: _read(s, (SEPARATE[k],), f"{path}: Meas.{k}") for k, s in streams.items()}
    t = read["Acc"][0]
    lo = max(r[0][0] for r in read.values())
    hi = min(r[0][-1] for r in read.values())
    if hi - lo < MIN_OVERLAP * (t[-1] - t[0]):
        spans = ", ".join(f"{k} {r[0][0]:.3f}–{r[0][-1]:.3f} s" for k, r in read.items())
        raise DeviceImportError(f"{path}: the streams do not overlap ({spans} on the sensor's "
                                f"clock); they must cover at least {MIN_OVERLAP:.0%} of the "
                                "accelerometer's span together")
    keep = (t >= lo) & (t <= hi)
    t = t[keep]

    def on_t(k: str) -> np.ndarray:
        ts, (x,) = read[k]
        return np.stack([np.interp(t, ts, x[:, j]) for j in range(3)], 1)

    return t, read["Acc"][1][0][keep], on_t("Gyro"), on_t("Magn") if "Magn" in read else None


def _sample_times(stamps: list[tuple[int, int]]) -> np.ndarray:
    ts = np.array([s for s, _ in stamps], dtype=float) * MS
    n = np.array([k for _, k in stamps])
    step = np.diff(ts) / n[:-1]
    last = float(np.median(step)) if len(step) else 0.01
    step = np.append(step, last)
    return np.concatenate([t + np.arange(k) * d for t, k, d in zip(ts, n, step, strict=True)])


def _vec(x: np.ndarray) -> list[dict[str, float]]:
    return [{a: float(f"{v:.7g}") for a, v in zip("xyz", row, strict=True)} for row in x]


def _packets(time: np.ndarray, arrays: dict[str, np.ndarray], packet: int) -> list[dict]:
    return [{"Timestamp": int(round(time[i] / MS)),
             **{k: _vec(x[i:i + packet]) for k, x in arrays.items()}}
            for i in range(0, len(time), packet)]


def write_movesense(s: ImuStream, path: str | Path, packet: int = 8,
                    separate: bool = False) -> Path:
    """`s` as a Movesense DataLogger log in JSON: packets of `packet` samples, timestamps in
    whole milliseconds on the stream's clock (which must not be negative); IMU9 when the
    stream has a magnetometer, else IMU6, or with `separate` Acc, Gyro (and Magn) logs."""
    if s.time[0] < 0:
        raise ValueError("Movesense timestamps count milliseconds from the sensor's start: "
                         "the stream's times must not be negative")
    path = Path(path)
    arrays = {"ArrayAcc": s.acc, "ArrayGyro": s.gyro / GYRO_UNITS["deg/s"]}
    if s.mag is not None:
        arrays["ArrayMagn"] = s.mag
    if separate:
        names = {v: k for k, v in SEPARATE.items()}
        meas = {names[k]: _packets(s.time, {k: x}, packet) for k, x in arrays.items()}
    else:
        meas = {"IMU9" if s.mag is not None else "IMU6": _packets(s.time, arrays, packet)}
    path.write_text(json.dumps({"Meas": meas}))
    return path
