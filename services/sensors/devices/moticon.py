"""Moticon OpenGo insoles: the OpenGo Software's text export (.txt), read and written.

The layout, as in the exports Moticon publishes with its moticon-opengo library: `# key:
value` comment lines (start time, duration, sensor insoles, size, …), then a comment line
`# time<TAB>left pressure 1[N/cm²] … left pressure 16[N/cm²]<TAB>left acceleration X[g] …
left angular X[dps] …<TAB>left total force[N]<TAB>left center of pressure X[-0.5...+0.5]
<TAB>left center of pressure Y[-0.5...+0.5]<TAB>right …`, then one tab-separated row per
sample on the two insoles' common clock (s), a side's cells empty before it starts or after
it stops. Units are read from the brackets.

The export gives each insole's total force and CoP, normalised to the insole (−0.5…+0.5); the
16 cells' layout is not in the file, so the force and CoP are used and the cells kept. The
CoP axes are taken as Y along the insole (heel −0.5 → toe +0.5) and X across it (+ lateral),
and are turned into the insole frame (origin under the ankle, HEEL_TO_ANKLE of the foot length
ahead of the heel) with the foot length and INSOLE_WIDTH_FRAC of it as the width.
"""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np

from services.sensors.devices.raw import (
    ACC_UNITS,
    GYRO_UNITS,
    PRESSURE_UNITS,
    DeviceImportError,
    ImuStream,
    InsoleStream,
)

CELLS = 16
HEEL_TO_ANKLE = 0.25
INSOLE_WIDTH_FRAC = 0.38
_UNIT = re.compile(r"^(?P<name>.*?)\s*\[(?P<unit>[^\]]*)\]$")


def _columns(header: str) -> list[tuple[str, str]]:
    out = []
    for cell in header.lstrip("#").strip().split("\t"):
        m = _UNIT.match(cell.strip())
        out.append((m["name"].lower(), m["unit"]) if m else (cell.strip().lower(), ""))
    return out


def read_moticon(path: str | Path, foot_length_m: float) -> dict[str, InsoleStream]:
    """Both insoles of an OpenGo text export (see the module docstring)."""
    path = Path(path)
    if not path.is_file():
        raise DeviceImportError(f"{path}: no such file")
    lines = path.read_text(errors="replace").splitlines()
    head = [i for i, ln in enumerate(lines) if ln.startswith("#")]
    if not head or "\ttime" not in "\t" + lines[head[-1]].lstrip("# "):
        raise DeviceImportError(f"{path}: not an OpenGo text export (no '# time' header line)")
    cols = _columns(lines[head[-1]])
    index = {name: (k, unit) for k, (name, unit) in enumerate(cols)}
    rows = []
    for n, ln in enumerate(lines[head[-1] + 1:], start=head[-1] + 2):
        if not ln.strip():
            continue
        cells = ln.split("\t")
        row = []
        for k, c in enumerate(cells):
            try:
                row.append(float(c) if c.strip() else np.nan)
            except ValueError:
                name = cols[k][0] if k < len(cols) else f"cell {k + 1}"
                raise DeviceImportError(f"{path}, line {n}, column '{name}': {c[:20]!r} is "
                                        "not a number") from None
        rows.append(row + [np.nan] * (len(cols) - len(cells)))
    data = np.array(rows, dtype=float)
    if data.ndim != 2 or len(data) < 10:
        raise DeviceImportError(f"{path}: fewer than 10 samples")
    out = {}
    for side in ("left", "right"):
        out[side] = _side(path, data, index, side, foot_length_m)
    return out


def _get(path: Path, data: np.ndarray, index: dict, name: str, units: dict[str, float]
         ) -> np.ndarray:
    if name not in index:
        raise DeviceImportError(f"{path}: no column '{name}'")
    k, unit = index[name]
    u = unit.lower().replace("²", "2")
    if u not in units:
        raise DeviceImportError(f"{path}: column '{name}' in [{unit}], not one of "
                                + ", ".join(units))
    return data[:, k] * units[u]


def _side(path: Path, data: np.ndarray, index: dict, side: str, foot_length_m: float
          ) -> InsoleStream:
    force = _get(path, data, index, f"{side} total force", {"n": 1.0})
    ok = np.isfinite(force)
    if ok.sum() < 10:
        raise DeviceImportError(f"{path}: the {side} insole has fewer than 10 samples")
    t = data[ok, index["time"][0]] if "time" in index else None
    if t is None:
        raise DeviceImportError(f"{path}: no time column")
    pressure = np.stack([_get(path, data, index, f"{side} pressure {i + 1}", PRESSURE_UNITS)
                         for i in range(CELLS)], 1)[ok]
    acc = np.stack([_get(path, data, index, f"{side} acceleration {a}", ACC_UNITS)
                    for a in "XYZ".lower()], 1)[ok] if f"{side} acceleration x" in index \
        else None
    gyro = np.stack([_get(path, data, index, f"{side} angular {a}", GYRO_UNITS)
                     for a in "xyz"], 1)[ok] if f"{side} angular x" in index else None
    norm = {"-0.5...+0.5": 1.0}
    cx = _get(path, data, index, f"{side} center of pressure x", norm)[ok]
    cy = _get(path, data, index, f"{side} center of pressure y", norm)[ok]
    cop = np.stack([(cy + 0.5 - HEEL_TO_ANKLE) * foot_length_m,
                    cx * INSOLE_WIDTH_FRAC * foot_length_m], 1)
    imu = None if acc is None or gyro is None else ImuStream(t, acc, gyro, source=str(path))
    return InsoleStream(time=t, pressure=np.nan_to_num(pressure), cells=None, imu=imu,
                        source=f"{path} ({side})", force=force[ok], cop=np.nan_to_num(cop))


def write_moticon(left: InsoleStream, right: InsoleStream, right_to_left_s, path: str | Path,
                  foot_length_m: float) -> Path:
    """An OpenGo text export of two insoles (16 cells each, with their IMUs), both on the
    left insole's clock: `right_to_left_s` maps right-insole times to it."""
    path = Path(path)
    t = left.time
    header = ["time"]
    cols = [t]
    for side, s, tt in (("left", left, left.time), ("right", right, right_to_left_s(right.time))):
        if s.cells is None or s.cells.shape[0] != CELLS or s.imu is None:
            raise ValueError(f"{side}: an OpenGo insole has {CELLS} cells and an IMU")
        inside = (t >= tt[0]) & (t <= tt[-1])

        def at(x: np.ndarray, tt: np.ndarray = tt, inside: np.ndarray = inside) -> np.ndarray:
            return np.where(inside, np.interp(t, tt, x), np.nan)

        force = (np.clip(s.pressure, 0, None) * 1000.0 * s.cells[:, 2]).sum(1)
        cop = (np.clip(s.pressure, 0, None) * s.cells[:, 2]) @ s.cells[:, :2] / np.maximum(
            (np.clip(s.pressure, 0, None) * s.cells[:, 2]).sum(1), 1e-12)[:, None]
        header += [f"{side} pressure {i + 1}[N/cm²]" for i in range(CELLS)]
        cols += [at(s.pressure[:, i] / 10.0) for i in range(CELLS)]
        header += [f"{side} acceleration {a}[g]" for a in "XYZ"]
        cols += [at(s.imu.acc[:, i] / ACC_UNITS["g"]) for i in range(3)]
        header += [f"{side} angular {a}[dps]" for a in "XYZ"]
        cols += [at(s.imu.gyro[:, i] / GYRO_UNITS["deg/s"]) for i in range(3)]
        header += [f"{side} total force[N]", f"{side} center of pressure X[-0.5...+0.5]",
                   f"{side} center of pressure Y[-0.5...+0.5]"]
        cols += [at(force), at(cop[:, 1] / (INSOLE_WIDTH_FRAC * foot_length_m)),
                 at(cop[:, 0] / foot_length_m + HEEL_TO_ANKLE - 0.5)]
    table = np.column_stack(cols)
    lines = ["# Start time: simulated", f"# Duration: {t[-1] - t[0]:.3f}",
             "# Sensor insoles: Left SIM1, Right SIM2", "# Recording type: normal",
             "# " + "\t".join(header)]
    lines += ["\t".join("" if not np.isfinite(v) else f"{v:.6f}" for v in row) for row in table]
    path.write_text("\n".join(lines) + "\n")
    return path
