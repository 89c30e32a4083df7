"""OpenSim's text files, read and written: .trc markers and .mot / .sto storages.

.trc: header values separated by any run of tabs or spaces; marker names are the non-empty
cells of the name line (trailing empty cells and runs of tabs ignored); the number of markers
is what the data rows hold (NumMarkers or the name line disagreeing is a warning, not an
error); empty cells are missing samples (NaN); CRLF or LF; Units mm, cm or m.

.mot / .sto: OpenSim Storage versions 1 and 2 (key=value header lines up to `endheader`,
`inDegrees` read and kept), columns separated by tabs or spaces. What the columns mean
(plates, forces, feet) is the lab import's (services/lab/opensim.py).
"""

from __future__ import annotations

import math
import re
from pathlib import Path
from typing import Any

import numpy as np

from services.formats.axes import UNIT_M, FormatError, up_rotation


def _number(cell: str) -> float:
    c = cell.strip()
    return float(c) if c else math.nan


def read_trc(path: str | Path, warnings: list[str] | None = None
             ) -> tuple[np.ndarray, dict[str, np.ndarray], str]:
    """An OpenSim .trc file: times (T,), markers {name: (T, 3)} in the file's units and axes,
    and the units. Disagreements the data settles are appended to `warnings`."""
    path = Path(path)
    if not path.is_file():
        raise FormatError(f"{path}: no such file")
    lines = path.read_text(errors="replace").splitlines()
    if len(lines) < 5 or not lines[0].startswith("PathFileType"):
        raise FormatError(f"{path}: not a .trc file (no PathFileType header)")
    keys, vals = lines[1].split(), lines[2].split()
    if len(keys) != len(vals):
        raise FormatError(f"{path}, line 3: {len(vals)} header values for {len(keys)} "
                             f"header names on line 2")
    header = dict(zip(keys, vals, strict=True))
    units = header.get("Units", "mm").lower()
    if units not in UNIT_M:
        raise FormatError(f"{path}, line 3: Units {header.get('Units')!r} is not one of "
                             "mm, cm, m")
    names = [n.strip() for n in lines[3].split("\t")[2:] if n.strip()]
    rows, numbers = [], []
    for k, ln in enumerate(lines[4:], start=5):
        cells = ln.split("\t") if "\t" in ln else ln.split()
        if not ln.strip() or not re.fullmatch(r"[+-]?\d+(\.\d*)?([eE][+-]?\d+)?",
                                              cells[0].strip()):
            continue  # the X1 Y1 Z1 line, blank lines
        while cells and not cells[-1].strip():
            cells.pop()
        try:
            numbers.append([_number(c) for c in cells])
        except ValueError as e:
            raise FormatError(f"{path}, line {k}: unreadable number ({e})") from None
        rows.append(k)
    if not numbers:
        raise FormatError(f"{path}: no data rows")
    width = max(len(r) for r in numbers)
    if width < 5:
        raise FormatError(f"{path}, line {rows[0]}: a data row needs Frame#, Time and at "
                             "least one marker's X Y Z")
    data = np.full((len(numbers), width), np.nan)
    for i, r in enumerate(numbers):
        data[i, :len(r)] = r
    n = -(-(width - 2) // 3)
    data = np.pad(data, ((0, 0), (0, 2 + 3 * n - width)), constant_values=np.nan)
    notes = warnings if warnings is not None else []
    declared = header.get("NumMarkers")
    if declared is not None and declared.isdigit() and int(declared) != n:
        notes.append(f"{path.name}: NumMarkers {declared} in the header, but the data holds "
                     f"{n} markers, using the data")
    if len(names) != n:
        notes.append(f"{path.name}: the name line names {len(names)} markers, the data holds "
                     f"{n}, " + ("extra names ignored" if len(names) > n
                                 else "unnamed markers called M<k>"))
    names = (names + [f"M{k + 1}" for k in range(len(names), n)])[:n]
    times = data[:, 1]
    markers = {nm: data[:, 2 + 3 * i: 5 + 3 * i] for i, nm in enumerate(names)}
    return times, markers, units


def trc_text(markers: dict[str, np.ndarray], rate: float, *, name: str = "markers.trc",
             t0: float = 0.0, units: str = "mm", up: str = "y") -> str:
    """Markers {name: (T, 3) m, our world} as OpenSim .trc text in `units` with vertical axis
    `up` (OpenSim's own: y); NaN samples are left empty."""
    if units not in UNIT_M:
        raise FormatError(f"units {units!r} is not one of mm, cm, m")
    names = list(markers)
    T = next(iter(markers.values())).shape[0]
    M = up_rotation(up).T  # ours → file
    data = np.concatenate([markers[n] @ M.T / UNIT_M[units] for n in names], axis=1)
    lines = [f"PathFileType\t4\t(X/Y/Z)\t{name}",
             "DataRate\tCameraRate\tNumFrames\tNumMarkers\tUnits\tOrigDataRate\t"
             "OrigDataStartFrame\tOrigNumFrames",
             f"{rate:g}\t{rate:g}\t{T}\t{len(names)}\t{units}\t{rate:g}\t1\t{T}",
             "Frame#\tTime\t" + "\t".join(f"{n}\t\t" for n in names).rstrip("\t"),
             "\t\t" + "\t".join(f"X{i + 1}\tY{i + 1}\tZ{i + 1}" for i in range(len(names))),
             ""]
    for t in range(T):
        cells = ["" if not np.isfinite(v) else f"{v:.5f}" for v in data[t]]
        lines.append(f"{t + 1}\t{t0 + t / rate:.6f}\t" + "\t".join(cells))
    return "\n".join(lines) + "\n"


def write_trc(markers: dict[str, np.ndarray], rate: float, path: str | Path,
              **kwargs: Any) -> Path:
    """Write `trc_text(markers, rate, **kwargs)` to path."""
    path = Path(path)
    path.write_text(trc_text(markers, rate, name=path.name, **kwargs))
    return path


def read_mot(path: str | Path) -> tuple[list[str], np.ndarray, dict[str, str]]:
    """An OpenSim Storage (.mot / .sto, version 1 or 2): column names, data (N, C) and the
    header fields."""
    path = Path(path)
    if not path.is_file():
        raise FormatError(f"{path}: no such file")
    lines = path.read_text(errors="replace").splitlines()
    try:
        end = next(i for i, ln in enumerate(lines) if ln.strip().lower() == "endheader")
    except StopIteration:
        raise FormatError(f"{path}: not an OpenSim storage (no 'endheader' line)") from None
    header = {}
    for ln in lines[:end]:
        if "=" in ln:
            k, v = ln.split("=", 1)
            header[k.strip()] = v.strip()
    version = header.get("version", "1")
    if version not in ("1", "2"):
        raise FormatError(f"{path}: storage version {version!r}; versions 1 and 2 are read")
    if header.get("inDegrees", "no").lower() not in ("yes", "no"):
        raise FormatError(f"{path}: inDegrees={header['inDegrees']!r} must be yes or no")
    if end + 1 >= len(lines):
        raise FormatError(f"{path}: no column names after 'endheader'")
    cols = lines[end + 1].split()
    rows = [(k, ln.split()) for k, ln in enumerate(lines[end + 2:], start=end + 3)
            if ln.strip()]
    data = np.empty((len(rows), len(cols)))
    for i, (k, cells) in enumerate(rows):
        if len(cells) < len(cols):
            raise FormatError(f"{path}, line {k}: {len(cells)} values for {len(cols)} "
                                 "columns")
        try:
            data[i] = [float(c) for c in cells[:len(cols)]]
        except ValueError:
            raise FormatError(f"{path}, line {k}: a value that is not a number") from None
    if "nRows" in header and header["nRows"].isdigit() and int(header["nRows"]) != len(rows):
        raise FormatError(f"{path}: nRows={header['nRows']} but {len(rows)} data rows")
    return cols, data, header
