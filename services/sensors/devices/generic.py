"""The generic raw layout: a folder with one CSV per device and a small manifest.

`manifest.yaml`:

    subject: {height_m: 1.75, mass_kg: 72}
    clock: independent        # or "shared": the devices' timestamps share one time base
    devices:
      - {file: left_wrist.csv, type: imu, location: left_wrist, rate_hz: 100,
         units: {time: s, acc: m/s2, gyro: rad/s}, model: "watch app v2"}
      - {file: left_insole.csv, type: insole, location: left, rate_hz: 100,
         cells: cells.csv, units: {time: s, pressure: kPa, acc: g, gyro: deg/s}}
      - {file: opengo.txt, format: moticon}   # both insoles from a Moticon OpenGo export
      - {file: right_wrist.json, format: movesense, location: right_wrist}  # a Movesense log
      ...

`subject.foot_length_m` (default FOOT_LENGTH_FRAC × height) scales exports that give the CoP
normalised to the insole (Moticon).

IMU CSV columns: `time, acc_x, acc_y, acc_z, gyro_x, gyro_y, gyro_z` and optionally
`mag_x, mag_y, mag_z` and `quat_w, quat_x, quat_y, quat_z` (the device's own orientation,
sensor → earth, z up). Insole CSV: `time, p1 … pK` (one column per cell, in the cell map's
order) and optionally the insole's own IMU columns as above. Cell map CSV: `x_m, y_m, area_m2`
per cell, insole frame. Units: time s / ms / us, acc m/s2 / g / mg, gyro rad/s / deg/s,
pressure kPa / N/cm2 / Pa. `rate_hz` is the nominal rate, checked against the timestamps.
"""

from __future__ import annotations

import csv
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from services.sensors.devices.raw import (
    ACC_UNITS,
    GYRO_UNITS,
    IMU_LOCATIONS,
    INSOLE_LOCATIONS,
    PRESSURE_UNITS,
    TIME_UNITS,
    DeviceImportError,
    ImuStream,
    InsoleStream,
    RawRecording,
)
from services.yaml_files import read_yaml

MANIFEST = "manifest.yaml"
FOOT_LENGTH_FRAC = 0.152  # foot length / height (adult anthropometry)
IMU_COLUMNS = ("acc_x", "acc_y", "acc_z", "gyro_x", "gyro_y", "gyro_z")
RATE_TOLERANCE = 0.05  # the timestamps' rate may differ from rate_hz by this fraction


def _table(path: Path) -> dict[str, np.ndarray]:
    """A numeric CSV as columns; errors name the file and line."""
    if not path.is_file():
        raise DeviceImportError(f"{path}: no such file")
    with path.open(newline="") as f:
        rows = list(csv.reader(f))
    if len(rows) < 2:
        raise DeviceImportError(f"{path}: needs a header line and data rows")
    header = [h.strip() for h in rows[0]]
    data = np.empty((len(rows) - 1, len(header)))
    for i, row in enumerate(rows[1:]):
        if len(row) != len(header):
            raise DeviceImportError(f"{path}, line {i + 2}: {len(row)} values for "
                                    f"{len(header)} columns")
        for k, c in enumerate(row):
            try:
                data[i, k] = float(c)
            except ValueError:
                raise DeviceImportError(f"{path}, line {i + 2}, column {header[k]}: "
                                        f"{c[:20]!r} is not a number") from None
    return {h: data[:, k] for k, h in enumerate(header)}


def _number(mapping: dict[str, Any], key: str, where: str) -> float:
    """mapping[key] as a float, else DeviceImportError naming the field."""
    try:
        return float(mapping[key])
    except (TypeError, ValueError):
        raise DeviceImportError(f"{where}: {key} {mapping[key]!r} is not a number") from None


def _file(folder: Path, name: Any, where: str) -> Path:
    """The recording's file `name`, which must lie inside its folder."""
    if not isinstance(name, str) or not name.strip():
        raise DeviceImportError(f"{where}: file {name!r} must be a file name")
    path = Path(name)
    if path.is_absolute() or ".." in path.parts:
        raise DeviceImportError(f"{where}: file {name!r} must be inside the recording's "
                                "folder")
    return folder / path


def _unit(table: dict[str, float], units: dict[str, Any], key: str, default: str,
          where: str) -> float:
    name = str(units.get(key, default)).strip().lower().replace("²", "2")
    if name not in table:
        raise DeviceImportError(f"{where}: units.{key} {name!r} is not one of "
                                + ", ".join(table))
    return table[name]


def _imu(cols: dict[str, np.ndarray], units: dict[str, Any], where: str,
         required: bool = True) -> ImuStream | None:
    missing = [c for c in ("time", *IMU_COLUMNS) if c not in cols]
    if missing:
        if not required and missing == list(IMU_COLUMNS):
            return None
        raise DeviceImportError(f"{where}: missing columns " + ", ".join(missing))
    t = cols["time"] * _unit(TIME_UNITS, units, "time", "s", where)
    acc = np.stack([cols[c] for c in IMU_COLUMNS[:3]], 1) * _unit(ACC_UNITS, units, "acc",
                                                                  "m/s2", where)
    gyro = np.stack([cols[c] for c in IMU_COLUMNS[3:]], 1) * _unit(GYRO_UNITS, units, "gyro",
                                                                   "rad/s", where)
    mag = np.stack([cols[f"mag_{a}"] for a in "xyz"], 1) if "mag_x" in cols else None
    quat = np.stack([cols[f"quat_{a}"] for a in "wxyz"], 1) if "quat_w" in cols else None
    return ImuStream(time=t, acc=acc, gyro=gyro, mag=mag, quat=quat, source=where)


def _check_rate(stream_t: np.ndarray, entry: dict[str, Any], where: str) -> None:
    if "rate_hz" not in entry:
        return
    rate = (len(stream_t) - 1) / (stream_t[-1] - stream_t[0])
    nominal = _number(entry, "rate_hz", where)
    if nominal <= 0:
        raise DeviceImportError(f"{where}: rate_hz {nominal:g} must be positive")
    if abs(rate / nominal - 1.0) > RATE_TOLERANCE:
        raise DeviceImportError(f"{where}: timestamps give {rate:.1f} Hz, the manifest says "
                                f"rate_hz {nominal:g} (check units.time)")


def read_generic(folder: str | Path) -> RawRecording:
    """A recording in the generic layout (see the module docstring)."""
    folder = Path(folder)
    mpath = folder / MANIFEST
    if not mpath.is_file():
        raise DeviceImportError(f"{folder}: no {MANIFEST} (see the generic device layout)")
    man = read_yaml(mpath, DeviceImportError, str(mpath))
    if not isinstance(man, dict) or not isinstance(man.get("devices"), list):
        raise DeviceImportError(f"{mpath}: needs 'subject' and a 'devices' list")
    subj = man.get("subject") or {}
    if not isinstance(subj, dict) or "height_m" not in subj or "mass_kg" not in subj:
        raise DeviceImportError(f"{mpath}: subject needs height_m and mass_kg")
    clock = str(man.get("clock", "independent"))
    if clock not in ("shared", "independent"):
        raise DeviceImportError(f"{mpath}: clock {clock!r} must be shared or independent")
    rec = RawRecording(imus={}, insoles={}, height_m=_number(subj, "height_m", f"{mpath}: "
                                                             "subject"),
                       mass_kg=_number(subj, "mass_kg", f"{mpath}: subject"),
                       shared_clock=clock == "shared", source=str(folder))
    foot = (_number(subj, "foot_length_m", f"{mpath}: subject") if "foot_length_m" in subj
            else FOOT_LENGTH_FRAC * rec.height_m)
    given: dict[str, int] = {}  # device key → the manifest entry that gave it
    for k, entry in enumerate(man["devices"]):
        where = f"{mpath}: devices[{k}]"
        if isinstance(entry, dict) and "file" in entry:
            entry = {**entry, "file": _file(folder, entry["file"], where)}
        if isinstance(entry, dict) and entry.get("format") == "moticon" and "file" in entry:
            from services.sensors.devices.moticon import read_moticon

            for side in INSOLE_LOCATIONS:  # an OpenGo export holds both insoles
                _once(given, f"{side}_insole", k, where)
            for side, stream in read_moticon(entry["file"], foot).items():
                rec.insoles[side] = stream
                rec.devices[f"{side}_insole"] = {
                    "model": f"Moticon OpenGo ({entry['file'].name})"}
            continue
        if isinstance(entry, dict) and entry.get("format") == "movesense" and "file" in entry:
            _once(given, str(entry.get("location")), k, where)
            _movesense(rec, entry, where)
            continue
        if not isinstance(entry, dict) or "file" not in entry or "location" not in entry:
            raise DeviceImportError(f"{where}: needs file, type and location")
        kind, loc = entry.get("type"), entry["location"]
        _once(given, str(loc) if kind == "imu" else f"{loc}_insole", k, where)
        units = entry.get("units") or {}
        cols = _table(entry["file"])
        where = str(entry["file"])
        if kind == "imu":
            if loc not in IMU_LOCATIONS:
                raise DeviceImportError(f"{where}: IMU location {loc!r} is not one of "
                                        + ", ".join(IMU_LOCATIONS))
            rec.imus[loc] = _imu(cols, units, where)
            _check_rate(rec.imus[loc].time, entry, where)
        elif kind == "insole":
            if loc not in INSOLE_LOCATIONS:
                raise DeviceImportError(f"{where}: insole location {loc!r} is not left or "
                                        "right")
            rec.insoles[loc] = _insole(folder, entry, cols, units, where)
        else:
            raise DeviceImportError(f"{where}: type {kind!r} must be imu or insole")
        rec.devices[loc if kind == "imu" else f"{loc}_insole"] = {
            "model": str(entry.get("model", f"{kind} ({entry['file'].name})"))}
    rec.check()
    return rec


def _once(given: dict[str, int], key: str, k: int, where: str) -> None:
    """Record that manifest entry k gives device `key`; refuse a device given twice."""
    if key in given:
        raise DeviceImportError(f"{where}: {key} is already given by devices[{given[key]}]; "
                                "one recording holds one stream per device")
    given[key] = k


def _movesense(rec: RawRecording, entry: dict[str, Any], where: str) -> None:
    from services.sensors.devices.movesense import read_movesense

    loc = entry.get("location")
    if loc not in IMU_LOCATIONS:
        raise DeviceImportError(f"{where}: a Movesense sensor needs a location, one of "
                                + ", ".join(IMU_LOCATIONS))
    stream = read_movesense(entry["file"])
    _check_rate(stream.time, entry, str(entry["file"]))
    rec.imus[loc] = stream
    rec.devices[loc] = {"model": str(entry.get("model", f"Movesense ({entry['file'].name})"))}


def _insole(folder: Path, entry: dict[str, Any], cols: dict[str, np.ndarray],
            units: dict[str, Any], where: str) -> InsoleStream:
    if "cells" not in entry:
        raise DeviceImportError(f"{where}: an insole needs 'cells' (its cell map CSV)")
    cells_path = _file(folder, entry["cells"], f"{where}: cells")
    cmap = _table(cells_path)
    if any(c not in cmap for c in ("x_m", "y_m", "area_m2")):
        raise DeviceImportError(f"{cells_path}: needs columns x_m, y_m, area_m2")
    cells = np.stack([cmap["x_m"], cmap["y_m"], cmap["area_m2"]], 1)
    names = [f"p{i + 1}" for i in range(len(cells))]
    missing = [n for n in ("time", *names) if n not in cols]
    if missing:
        raise DeviceImportError(f"{where}: missing columns {', '.join(missing[:5])}"
                                + (" …" if len(missing) > 5 else "")
                                + f" ({len(cells)} cells in the cell map)")
    t = cols["time"] * _unit(TIME_UNITS, units, "time", "s", where)
    p = np.stack([cols[n] for n in names], 1) * _unit(PRESSURE_UNITS, units, "pressure",
                                                      "kPa", where)
    imu = _imu(cols, units, where, required=False)
    _check_rate(t, entry, where)
    return InsoleStream(time=t, pressure=p, cells=cells, imu=imu, source=where)


def _write_csv(path: Path, header: list[str], data: np.ndarray) -> None:
    with path.open("w", newline="") as f:
        w = csv.writer(f)
        w.writerow(header)
        w.writerows([[f"{v:.9g}" for v in row] for row in data])


def _imu_columns(s: ImuStream) -> tuple[list[str], list[np.ndarray]]:
    head, cols = list(IMU_COLUMNS), [s.acc, s.gyro]
    if s.mag is not None:
        head += ["mag_x", "mag_y", "mag_z"]
        cols.append(s.mag)
    if s.quat is not None:
        head += ["quat_w", "quat_x", "quat_y", "quat_z"]
        cols.append(s.quat)
    return head, cols


def write_generic(rec: RawRecording, folder: str | Path, rate_hz: dict[str, float]) -> Path:
    """Write `rec` in the generic layout (SI units); returns the folder."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    devices: list[dict[str, Any]] = []
    for loc, s in rec.imus.items():
        head, cols = _imu_columns(s)
        _write_csv(folder / f"{loc}.csv", ["time", *head], np.column_stack([s.time, *cols]))
        devices.append({"file": f"{loc}.csv", "type": "imu", "location": loc,
                        "rate_hz": rate_hz[loc], "units": {"time": "s", "acc": "m/s2",
                                                           "gyro": "rad/s"}})
    for loc, s in rec.insoles.items():
        _write_csv(folder / f"cells_{loc}.csv", ["x_m", "y_m", "area_m2"], s.cells)
        head = ["time", *[f"p{i + 1}" for i in range(s.cells.shape[0])]]
        cols = [s.time, s.pressure]
        if s.imu is not None:
            h, c = _imu_columns(s.imu)
            head += h
            cols += c
        _write_csv(folder / f"{loc}_insole.csv", head, np.column_stack(cols))
        devices.append({"file": f"{loc}_insole.csv", "type": "insole", "location": loc,
                        "rate_hz": rate_hz[f"{loc}_insole"], "cells": f"cells_{loc}.csv",
                        "units": {"time": "s", "pressure": "kPa", "acc": "m/s2",
                                  "gyro": "rad/s"}})
    man = {"subject": {"height_m": rec.height_m, "mass_kg": rec.mass_kg},
           "clock": "shared" if rec.shared_clock else "independent", "devices": devices}
    (folder / MANIFEST).write_text(yaml.safe_dump(man, sort_keys=False))
    return folder
