"""Session files read raw (format v1, `services.sensors.format`): a .npz archive or a CSV into
its arrays, metadata and the reader's problems, before validation; the CSV column layout the
writer uses too."""

from __future__ import annotations

import contextlib
import csv
import difflib
import io
import json
import zipfile
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from services.sensors.archive import MAX_META_BYTES, npz_problems
from services.sensors.schema import INSOLE_NAMES, SENSOR_NAMES, Problem

SUFFIXES = (".npz", ".csv")
META_PREFIX = "meta:"
MAX_CSV_REPORTS = 10
# CSV layout: array → (channel names, component names); no components: one column per channel.
_CSV_LAYOUT: dict[str, tuple[tuple[str, ...], tuple[str, ...]]] = {
    "time": ((), ()),
    "imu_ori": (SENSOR_NAMES, ("w", "x", "y", "z")),
    "imu_acc": (SENSOR_NAMES, ("x", "y", "z")),
    "insole_grf": (INSOLE_NAMES, ()),
    "insole_cop": (INSOLE_NAMES, ("x", "y")),
    "insole_contact": (INSOLE_NAMES, ()),
}


def csv_columns() -> list[tuple[str, str, tuple[int, ...]]]:
    """CSV columns in order: (column name, array name, index into the array's trailing dims)."""
    cols: list[tuple[str, str, tuple[int, ...]]] = []
    for name, (channels, comps) in _CSV_LAYOUT.items():
        if not channels:
            cols.append((name, name, ()))
        for c, channel in enumerate(channels):
            if comps:
                cols += [(f"{name}_{channel}_{k}", name, (c, j)) for j, k in enumerate(comps)]
            else:
                cols.append((f"{name}_{channel}", name, (c,)))
    return cols




@dataclass
class Raw:
    arrays: dict[str, np.ndarray] = field(default_factory=dict)
    meta: dict | None = None
    problems: list[Problem] = field(default_factory=list)
    unread: bool = False  # refused before reading (its problems are all there is to say)

    def add(self, field_name: str, problem: str) -> None:
        self.problems.append(Problem(field=field_name, problem=problem))


def _parse_meta(text: str, raw: Raw) -> None:
    if len(text) > MAX_META_BYTES:
        raw.add("meta", f"is {len(text):,} characters; at most {MAX_META_BYTES:,} (subject, "
                        "devices and short notes)")
        return
    try:
        meta = json.loads(text)
    except json.JSONDecodeError as e:
        raw.add("meta", f"is not valid JSON ({e.msg} at character {e.pos})")
        return
    if not isinstance(meta, dict):
        raw.add("meta", f"must be a JSON object, got {type(meta).__name__}")
        return
    raw.meta = meta


def _read_npz(path: Path, truth: bool = True) -> Raw:
    raw = Raw()
    raw.problems = npz_problems(path)  # sizes and types, before anything is decompressed
    if raw.problems:
        raw.unread = True
        return raw
    try:
        loaded = np.load(path, allow_pickle=False)
    except (OSError, ValueError, EOFError, zipfile.BadZipFile) as e:
        raw.add("file", f"cannot be read as a .npz archive of arrays ({e})")
        return raw
    if not isinstance(loaded, np.lib.npyio.NpzFile):
        raw.add("file", "holds a single .npy array, not a .npz archive of named arrays")
        return raw
    with loaded as z:
        for name in z.files:
            if not truth and name.startswith("truth_"):
                continue  # never decompressed
            try:
                arr = z[name]
            except (ValueError, OSError, zipfile.BadZipFile) as e:
                raw.add(name, f"cannot be read ({e}); arrays must be plain numbers")
                continue
            if not isinstance(arr, np.ndarray):
                raw.add(name, "is not a numpy array (a foreign file inside the archive)")
                continue
            if name != "meta":
                raw.arrays[name] = arr
            elif arr.dtype.kind in "US" and arr.size == 1:
                _parse_meta(str(arr.reshape(())[()]), raw)
            else:
                raw.add("meta", "must be a string array holding the metadata as JSON")
    return raw


def _parse_csv_rows(lines: list[tuple[int, str]], header: list[str], raw: Raw) -> np.ndarray:
    """Numbers of the data rows (N, columns); empty or unreadable cells become NaN, and each
    unreadable cell or short/long line is reported (the first few)."""
    ncols = len(header)
    if not lines:
        return np.empty((0, ncols))
    with contextlib.suppress(ValueError):
        data = np.loadtxt(
            io.StringIO("\n".join(s for _, s in lines)),
            delimiter=",",
            ndmin=2,
            dtype=np.float64,
            comments=None,
        )
        if data.shape == (len(lines), ncols):
            return data
    data = np.full((len(lines), ncols), np.nan)
    bad: list[tuple[str, str]] = []
    for row, (lineno, line) in enumerate(lines):
        cells = next(csv.reader([line]))
        if len(cells) != ncols:
            bad.append(
                (
                    "file",
                    f"line {lineno} (sample {row}) has {len(cells)} cells; the header has {ncols}",
                )
            )
        for j, cell in enumerate(cells[:ncols]):
            cell = cell.strip()
            if not cell:
                continue
            try:
                data[row, j] = float(cell)
            except ValueError:
                bad.append((header[j], f"line {lineno} (sample {row}): {cell!r} is not a number"))
    for field_name, problem in bad[:MAX_CSV_REPORTS]:
        raw.add(field_name, problem)
    if len(bad) > MAX_CSV_REPORTS:
        raw.add("file", f"{len(bad) - MAX_CSV_REPORTS} more unreadable cells or lines")
    return data


def _read_csv(path: Path) -> Raw:
    raw = Raw()
    try:
        text = path.read_text(encoding="utf-8-sig")
    except (OSError, UnicodeDecodeError) as e:
        raw.add("file", f"cannot be read as UTF-8 text ({e})")
        return raw
    lines = [(i + 1, s) for i, s in enumerate(text.splitlines()) if s.strip()]
    i = 0
    while i < len(lines) and lines[i][1].lstrip().startswith("#"):
        body = lines[i][1].lstrip()[1:].strip()
        if body.startswith(META_PREFIX):
            _parse_meta(body[len(META_PREFIX) :].strip(), raw)
        i += 1
    if i >= len(lines):
        raw.add("file", "has no header row of column names")
        return raw
    header = [c.strip() for c in next(csv.reader([lines[i][1]]))]
    dupes = sorted({c for c in header if header.count(c) > 1})
    if dupes:
        raw.add("file", "repeats column(s) " + ", ".join(dupes))
        return raw
    data = _parse_csv_rows(lines[i + 1 :], header, raw)
    _columns_to_arrays(header, data, raw)
    return raw


def _columns_to_arrays(header: list[str], data: np.ndarray, raw: Raw) -> None:
    index = {c: j for j, c in enumerate(header)}
    layout = csv_columns()
    known = {c for c, _, _ in layout}
    for name, (channels, comps) in _CSV_LAYOUT.items():
        cols = [(c, idx) for c, a, idx in layout if a == name]
        present = [c for c, _ in cols if c in index]
        if not present:
            continue
        missing = [c for c, _ in cols if c not in index]
        if missing:
            raw.add(
                name,
                "the CSV lacks column(s) "
                + ", ".join(missing[:6])
                + (f" and {len(missing) - 6} more" if len(missing) > 6 else ""),
            )
            continue
        shape = (
            data.shape[0],
            *((len(channels),) if channels else ()),
            *((len(comps),) if comps else ()),
        )
        arr = np.empty(shape)
        for c, idx in cols:
            arr[(slice(None), *idx)] = data[:, index[c]]
        raw.arrays[name] = arr
    for c in header:
        if c in known:
            continue
        if c.startswith("truth_"):
            raw.arrays[c] = data[:, index[c]]
            continue
        close = [k for k in known if k.replace("_", "") == c.replace("_", "")]
        close = close or difflib.get_close_matches(c, sorted(known), n=1, cutoff=0.8)
        hint = f" (did you mean {close[0]}?)" if close else ""
        raw.add(
            c,
            f"unknown column{hint}; format v1 CSV columns are time, imu_ori_<sensor>_w…z, "
            "imu_acc_<sensor>_x…z, insole_grf_<foot>, insole_cop_<foot>_x/y, "
            "insole_contact_<foot> (sensors "
            + ", ".join(SENSOR_NAMES)
            + "; feet "
            + ", ".join(INSOLE_NAMES)
            + "); raw pressure cells need .npz",
        )


def read_raw(path: str | Path, truth: bool = True) -> Raw:
    """The arrays and metadata of a session file as they are, with the problems found; without
    `truth`, a .npz's truth_* arrays are left unread (CSV carries none)."""
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix not in SUFFIXES:
        raw = Raw()
        raw.add(
            "file",
            f"unsupported extension {path.suffix or '(none)'!r}; upload a .npz or "
            ".csv session file",
        )
        return raw
    if not path.is_file():
        raw = Raw()
        raw.add("file", f"{path} does not exist or is not a file")
        return raw
    return _read_npz(path, truth) if suffix == ".npz" else _read_csv(path)


