"""Session file format v1 (DESIGN §5): the `Session`, its files, loading and resampling.

Files
* `.npz` (canonical): one array per format name (`schema.ARRAYS`: time, imu_ori, imu_acc,
  insole_grf, insole_cop, insole_contact, optional insole_pressure + insole_cells), any
  `truth_*` arrays, and `meta`: a 0-d string array holding the metadata as JSON.
* `.csv`: one row per sample. The first line is `# meta: {...}` (the metadata as one line of
  JSON), then the header, then the samples. Columns are `<array>_<channel>[_<component>]`:
  `time`, `imu_ori_left_wrist_w` … `imu_ori_right_foot_z`, `imu_acc_left_wrist_x` …,
  `insole_grf_left`, `insole_grf_right`, `insole_cop_left_x` …, `insole_contact_left`, ….
  Empty cells read as NaN. CSV carries neither truth arrays nor raw pressure cells (use .npz).

Writes are atomic: the file is written to a temporary name beside the target and renamed over
it, so a failed write leaves no partial file. `read_session` reads a complete file back as it
is; `load_session` is the ingest path: read, validate (raising `SessionInvalid` with every
problem), derive missing insole signals, normalise quaternions and resample to 60 Hz.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import IO

import numpy as np
from pydantic import ValidationError

from services.atomic import atomic_write
from services.body import rotations as rot
from services.sensors.files import META_PREFIX, SUFFIXES, Raw, csv_columns, read_raw
from services.sensors.insole import derive_contact, derive_insole_from_cells
from services.sensors.schema import (
    ARRAYS,
    INSOLE_NAMES,
    SENSOR_NAMES,
    Problem,
    SessionMeta,
    Subject,
)
from services.sensors.validation import validate

__all__ = [
    "INSOLE_NAMES",
    "SENSOR_NAMES",
    "Problem",
    "Session",
    "SessionInvalid",
    "SessionMeta",
    "Subject",
    "csv_columns",
    "derive_insole_from_cells",
    "load_and_validate",
    "load_session",
    "read_session",
    "resample_session",
    "validate",
    "write_session",
]

SESSION_ARRAYS = ("time", "imu_ori", "imu_acc", "insole_grf", "insole_cop", "insole_contact")
_CSV_FORMAT = "%.10g"
class SessionInvalid(ValueError):  # noqa: N818 (the name is the contract)
    """A session file that cannot be used; `problems` lists everything wrong with it."""

    def __init__(self, problems: list[Problem]) -> None:
        self.problems = list(problems)
        lines = "\n".join(f"  {p.field}: {p.problem}" for p in self.problems)
        super().__init__(f"{len(self.problems)} problem(s):\n{lines}")


@dataclass
class Session:
    """One recording in the world frame (z up, SI units), sensors in the fixed order.

    time (T,) s; imu_ori (T, 4, 4) w,x,y,z; imu_acc (T, 4, 3) m/s² free acceleration;
    insole_grf (T, 2) N; insole_cop (T, 2, 2) m, insole frame; insole_contact (T, 2) 0/1.
    `truth` holds any `truth_*` arrays, carried through untouched.
    """

    time: np.ndarray
    imu_ori: np.ndarray
    imu_acc: np.ndarray
    insole_grf: np.ndarray
    insole_cop: np.ndarray
    insole_contact: np.ndarray
    meta: SessionMeta
    truth: dict[str, np.ndarray] = field(default_factory=dict)

    def __post_init__(self) -> None:
        for name in SESSION_ARRAYS:
            setattr(self, name, np.asarray(getattr(self, name), dtype=np.float64))
        T = self.time.shape[0] if self.time.ndim == 1 else -1
        if T < 0:
            raise ValueError(f"time has shape {self.time.shape}; expected (T,)")
        for name in SESSION_ARRAYS[1:]:
            want = (T, *ARRAYS[name].trailing)
            if getattr(self, name).shape != want:
                raise ValueError(f"{name} has shape {getattr(self, name).shape}; expected {want}")
        for key in self.truth:
            if not key.startswith("truth_"):
                raise ValueError(f"truth array {key!r} must be named truth_*")
        if not isinstance(self.meta, SessionMeta):
            raise TypeError(f"meta must be a SessionMeta, got {type(self.meta).__name__}")

    @property
    def num_frames(self) -> int:
        return int(self.time.shape[0])

    @property
    def fps(self) -> float:
        """Sample rate from the time stamps (the metadata's for a single frame)."""
        if self.num_frames >= 2 and self.time[-1] > self.time[0]:
            return float((self.num_frames - 1) / (self.time[-1] - self.time[0]))
        if self.meta.sample_rate_hz:
            return float(self.meta.sample_rate_hz)
        raise ValueError("a session of one frame without sample_rate_hz has no sample rate")

    @property
    def duration(self) -> float:
        """Length in seconds: frames / fps."""
        return self.num_frames / self.fps

    def arrays(self) -> dict[str, np.ndarray]:
        """The format arrays by name, truth included."""
        return {**{n: getattr(self, n) for n in SESSION_ARRAYS}, **self.truth}


# ---------------------------------------------------------------- writing


def write_session(session: Session, path: str | Path) -> Path:
    """Write a session as .npz or .csv (by the suffix), atomically; returns the path."""
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix not in SUFFIXES:
        raise ValueError(f"{path}: unsupported extension {path.suffix!r}; use .npz or .csv")
    meta_json = session.meta.model_dump_json(exclude_none=True)
    if suffix == ".npz":
        arrays = session.arrays()

        def write(f: IO[bytes]) -> None:
            np.savez(f, **arrays, meta=np.array(meta_json))
    else:
        cols = csv_columns()
        data = np.stack([getattr(session, a)[(slice(None), *idx)] for _, a, idx in cols], axis=1)

        def write(f: IO[bytes]) -> None:
            f.write(f"# {META_PREFIX} {meta_json}\n".encode())
            f.write((",".join(c for c, _, _ in cols) + "\n").encode())
            np.savetxt(f, data, fmt=_CSV_FORMAT, delimiter=",")

    atomic_write(path, write)
    return path


def _merge(read: list[Problem], found: list[Problem]) -> list[Problem]:
    """Reader problems first; validation problems on a field the reader already reported
    (its array was left out, so validation calls it missing) are dropped."""
    fields = {p.field for p in read}
    keep = [
        p for p in found if not any(p.field == f or p.field.startswith(f + ".") for f in fields)
    ]
    return read + keep


def _all_problems(raw: Raw) -> list[Problem]:
    """Reading and validation problems; only the reading ones for a file that did not open."""
    if raw.unread or (not raw.arrays and any(p.field == "file" for p in raw.problems)):
        return raw.problems
    return _merge(raw.problems, validate(raw.arrays, raw.meta))


def load_and_validate(path: str | Path) -> list[Problem]:
    """Every problem of a session file (empty: valid); unreadable files give field "file"."""
    try:
        return _all_problems(read_raw(path))
    except Exception as e:  # never a traceback for a bad upload
        return [Problem(field="file", problem=f"cannot be read ({type(e).__name__}: {e})")]


# ---------------------------------------------------------------- sessions from files


def _meta_model(meta: dict | None) -> SessionMeta:
    try:
        return SessionMeta.model_validate(meta if meta is not None else {})
    except ValidationError as err:
        raise SessionInvalid(
            [
                Problem(field="meta." + ".".join(str(x) for x in e["loc"]), problem=e["msg"])
                for e in err.errors()
            ]
        ) from None


def _split_truth(arrays: dict[str, np.ndarray]) -> tuple[dict, dict]:
    truth = {k: v for k, v in arrays.items() if k.startswith("truth_")}
    return {k: v for k, v in arrays.items() if k not in truth}, truth


def read_session(path: str | Path) -> Session:
    """Read a complete session file as it is (every Session array present); no resampling.

    Raises SessionInvalid when the file cannot be read or lacks arrays; see `load_session` for
    raw uploads.
    """
    raw = read_raw(path)
    if raw.problems:
        raise SessionInvalid(raw.problems)
    arrays, truth = _split_truth(raw.arrays)
    missing = [
        Problem(field=n, problem="missing (load_session derives what it can)")
        for n in SESSION_ARRAYS
        if n not in arrays
    ]
    if missing:
        raise SessionInvalid(missing)
    meta = _meta_model(raw.meta)
    try:
        return Session(**{n: arrays[n] for n in SESSION_ARRAYS}, meta=meta, truth=truth)
    except ValueError as e:
        raise SessionInvalid([Problem(field="file", problem=str(e))]) from None


def load_session(path: str | Path, fps: float | None = None, truth: bool = True) -> Session:
    """Ingest a session file: validate, derive, normalise and resample it.

    Raises SessionInvalid listing every problem. Missing `insole_grf` / `insole_cop` come from
    raw pressure cells; missing `insole_contact` from vGRF (`insole.derive_contact`, with the
    subject's body weight). Quaternions are normalised; the result is resampled to `fps`
    (default: settings.fps, 60 Hz). Without `truth` any truth_* arrays are not read.
    """
    if fps is None:
        from services.settings import get_settings

        fps = get_settings().fps
    raw = read_raw(path, truth=truth)
    problems = _all_problems(raw)
    if problems:
        raise SessionInvalid(problems)
    meta = _meta_model(raw.meta)
    arrays, truth = _split_truth(raw.arrays)
    arrays = {k: np.asarray(v, dtype=np.float64) for k, v in arrays.items()}
    T = arrays["imu_ori"].shape[0]
    if "time" not in arrays:
        arrays["time"] = np.arange(T) / float(meta.sample_rate_hz)  # validated: present
    mass = meta.subject.mass_kg
    if "insole_pressure" in arrays:  # a device's own vGRF / CoP, when given, take precedence
        grf, cop, _ = derive_insole_from_cells(
            arrays["insole_pressure"], arrays["insole_cells"], mass
        )
        arrays.setdefault("insole_grf", grf)
        arrays.setdefault("insole_cop", cop)
    if "insole_contact" not in arrays:
        arrays["insole_contact"] = derive_contact(arrays["insole_grf"], mass)
    arrays["imu_ori"] = rot.quat_normalize(arrays["imu_ori"])
    session = Session(**{n: arrays[n] for n in SESSION_ARRAYS}, meta=meta, truth=truth)
    return resample_session(session, fps)


# ---------------------------------------------------------------- resampling


def _is_uniform(t: np.ndarray) -> bool:
    dt = np.diff(t)
    return bool(dt.size == 0 or np.max(np.abs(dt - np.median(dt))) <= 1e-6 * np.median(dt))


def _truth_kind(name: str, arr: np.ndarray) -> str:
    if arr.dtype == bool or np.issubdtype(arr.dtype, np.integer) or "contact" in name:
        return "nearest"
    if arr.shape[-1] == 4 and ("quat" in name or "ori" in name):
        return "slerp"
    return "linear"


def resample_session(session: Session, fps: float = 60.0) -> Session:
    """The session on a uniform `fps` grid from its first time stamp to its last.

    Vectors are interpolated linearly, quaternions by slerp, contact by the nearest sample;
    truth arrays with one row per frame the same way (by dtype and name: integer, bool or
    *contact* → nearest; *quat*/*ori* with 4 components → slerp; else linear); others untouched.
    A session already uniform at `fps` is returned as is.
    """
    if not fps > 0:
        raise ValueError(f"fps={fps} must be positive")
    t = session.time
    if session.num_frames < 2:
        raise ValueError("resampling needs at least two frames")
    if _is_uniform(t) and abs(session.fps - fps) <= 1e-9 * fps:
        return session
    n = int(np.floor((t[-1] - t[0]) * fps + 1e-6)) + 1
    new_t = t[0] + np.arange(n) / fps
    i0 = np.clip(np.searchsorted(t, new_t, side="right") - 1, 0, len(t) - 2)
    frac = np.clip((new_t - t[i0]) / (t[i0 + 1] - t[i0]), 0.0, 1.0)
    nearest = np.where(frac >= 0.5, i0 + 1, i0)

    def linear(a: np.ndarray) -> np.ndarray:
        w = frac.reshape(-1, *([1] * (a.ndim - 1)))
        return a[i0] * (1 - w) + a[i0 + 1] * w

    def slerp(q: np.ndarray) -> np.ndarray:
        return rot.quat_slerp(q[i0], q[i0 + 1], frac.reshape(-1, *([1] * (q.ndim - 2))))

    resample = {"linear": linear, "slerp": slerp, "nearest": lambda a: a[nearest]}
    truth: dict[str, np.ndarray] = {}
    for name, arr in session.truth.items():
        arr = np.asarray(arr)
        per_frame = arr.ndim >= 1 and arr.shape[0] == session.num_frames
        truth[name] = resample[_truth_kind(name, arr)](arr) if per_frame else arr
    meta = session.meta.model_copy(update={"sample_rate_hz": float(fps)})
    return replace(
        session,
        time=new_t,
        imu_ori=slerp(session.imu_ori),
        imu_acc=linear(session.imu_acc),
        insole_grf=linear(session.insole_grf),
        insole_cop=linear(session.insole_cop),
        insole_contact=session.insole_contact[nearest],
        meta=meta,
        truth=truth,
    )
