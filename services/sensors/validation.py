"""Session format v1 (DESIGN §5): the schema of arrays and metadata, and its validation.

`validate(raw, meta)` checks raw arrays (name → array) and a metadata dict against format v1 and
returns every problem it finds, each naming the field, the frames and sensor affected and the
expected unit or range, in words a clinician can act on. It never stops at the first problem.
`truth_*` arrays (ground truth of synthetic sessions) are not part of the upload contract and are
ignored here. The pydantic models `Subject` and `SessionMeta` enforce the same limits, so
metadata that passes `validate` always builds a `SessionMeta`.
"""

from __future__ import annotations

import difflib
import math
from dataclasses import dataclass
from typing import Any, Literal

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator

from services.body.skeleton import SENSOR_NAMES as _SKELETON_SENSORS
from services.signals import GRAVITY

SENSOR_NAMES: tuple[str, ...] = tuple(_SKELETON_SENSORS)
# One insole per foot sensor, named by side: ("left", "right").
INSOLE_NAMES: tuple[str, ...] = tuple(
    n.removesuffix("_foot") for n in SENSOR_NAMES if n.endswith("_foot")
)
FORMAT_VERSION = "1"

HEIGHT_RANGE_M = (0.5, 2.5)
MASS_RANGE_KG = (10.0, 300.0)
AGE_RANGE_Y = (0.0, 120.0)
FOOT_LENGTH_RANGE_M = (0.1, 0.4)
SAMPLE_RATE_RANGE_HZ = (10.0, 2000.0)
MIN_DURATION_S = 1.0
MAX_DURATION_S = 2 * 3600.0
QUAT_NORM_TOL = 0.1
ACC_LIMIT = 16 * GRAVITY  # m/s², the range of wrist and foot IMUs
GRF_TOLERANCE_N = 5.0  # vGRF down to −5 N is sensor offset, not a problem
PRESSURE_TOLERANCE_KPA = 5.0
COP_LIMIT_M = 0.3
RATE_MISMATCH = 0.02  # metadata rate vs time spacing, relative
GRAVITY_MEAN_BAND = (8.3, 11.3)  # typical |acc| this large and steady: gravity left in (m/s²)
G_UNIT_MEAN_BAND = (0.85, 1.15)  # …this, all values small: in g with gravity left in
G_UNIT_MIN_DURATION_S = 10.0
MAX_RUNS_LISTED = 4
MAX_NOTES_CHARS = 10_000
LB_PER_KG = 2.20462

META_KEYS = ("subject", "sample_rate_hz", "devices", "notes", "format_version")
SUBJECT_KEYS = ("height_m", "mass_kg", "sex", "age", "foot_length_m")


@dataclass(frozen=True)
class ArraySpec:
    """One array of the format: trailing shape (None: any size), unit, and its channels."""

    name: str
    trailing: tuple[int | None, ...]
    layout: str
    per_frame: bool = True
    channels: tuple[str, ...] = ()


ARRAYS: dict[str, ArraySpec] = {
    s.name: s
    for s in (
        ArraySpec("time", (), "T: seconds, strictly increasing"),
        ArraySpec(
            "imu_ori",
            (4, 4),
            "T×4×4: frames × sensors ("
            + ", ".join(SENSOR_NAMES)
            + ") × unit quaternion (w, x, y, z) of the segment in the world frame",
            channels=SENSOR_NAMES,
        ),
        ArraySpec(
            "imu_acc",
            (4, 3),
            "T×4×3: frames × sensors × free acceleration (x, y, z) in the "
            "world frame, m/s², gravity removed",
            channels=SENSOR_NAMES,
        ),
        ArraySpec(
            "insole_grf",
            (2,),
            "T×2: frames × feet (left, right), vertical ground reaction force in N",
            channels=INSOLE_NAMES,
        ),
        ArraySpec(
            "insole_cop",
            (2, 2),
            "T×2×2: frames × feet × centre of pressure (x toward the "
            "toes, y lateral) in the insole frame, m",
            channels=INSOLE_NAMES,
        ),
        ArraySpec(
            "insole_contact",
            (2,),
            "T×2: frames × feet, 0 (no contact) or 1 (contact)",
            channels=INSOLE_NAMES,
        ),
        ArraySpec(
            "insole_pressure",
            (2, None),
            "T×2×K: frames × feet × cells, pressure in kPa",
            channels=INSOLE_NAMES,
        ),
        ArraySpec(
            "insole_cells",
            (None, 3),
            "K×3: cells × (x m, y m, area m²) in the insole frame",
            per_frame=False,
        ),
    )
}
REQUIRED = ("imu_ori", "imu_acc", "insole_grf", "insole_cop")
FROM_CELLS = ("insole_grf", "insole_cop")  # not required when pressure cells are given


class Problem(BaseModel):
    """One thing wrong with a session: the field it concerns and what is wrong, in words."""

    field: str
    problem: str


class Subject(BaseModel):
    """The person wearing the sensors."""

    model_config = ConfigDict(extra="forbid")

    height_m: float = Field(ge=HEIGHT_RANGE_M[0], le=HEIGHT_RANGE_M[1])
    mass_kg: float = Field(ge=MASS_RANGE_KG[0], le=MASS_RANGE_KG[1])
    sex: str | None = None
    age: float | None = Field(default=None, ge=AGE_RANGE_Y[0], le=AGE_RANGE_Y[1])
    foot_length_m: float | None = Field(
        default=None, ge=FOOT_LENGTH_RANGE_M[0], le=FOOT_LENGTH_RANGE_M[1]
    )


class SessionMeta(BaseModel):
    """Session metadata. `devices` maps a sensor or insole name to a free description
    (model, serial, firmware, …); a list of descriptions each with a "name" is accepted too."""

    model_config = ConfigDict(extra="forbid")

    subject: Subject
    sample_rate_hz: float | None = Field(
        default=None, ge=SAMPLE_RATE_RANGE_HZ[0], le=SAMPLE_RATE_RANGE_HZ[1]
    )
    devices: dict[str, dict[str, Any]] = Field(default_factory=dict)
    notes: str = Field(default="", max_length=MAX_NOTES_CHARS)
    format_version: Literal["1"] = FORMAT_VERSION

    @field_validator("devices", mode="before")
    @classmethod
    def _devices(cls, value: Any) -> dict[str, dict[str, Any]]:
        devices, errors = parse_devices(value)
        if errors:
            raise ValueError("; ".join(f"{k}: {m}" if k else m for k, m in errors))
        return devices


def parse_devices(value: Any) -> tuple[dict[str, dict[str, Any]], list[tuple[str, str]]]:
    """Normalise `devices` (dict by name, or list of dicts with "name") to a dict by name.

    A plain string description becomes {"model": text}. Returns the devices and the errors as
    (name or "", message) pairs; unknown sensor names are errors.
    """
    known = SENSOR_NAMES + INSOLE_NAMES
    errors: list[tuple[str, str]] = []
    items: list[tuple[str, Any]] = []
    if value is None:
        return {}, []
    if isinstance(value, dict):
        items = [(str(k), v) for k, v in value.items()]
    elif isinstance(value, list):
        for i, entry in enumerate(value):
            if isinstance(entry, dict) and isinstance(entry.get("name"), str):
                items.append((entry["name"], {k: v for k, v in entry.items() if k != "name"}))
            else:
                errors.append(
                    (
                        f"[{i}]",
                        'each device in a list needs a "name" (one of ' + ", ".join(known) + ")",
                    )
                )
    else:
        return {}, [("", f"must be an object keyed by sensor name, got {type(value).__name__}")]
    devices: dict[str, dict[str, Any]] = {}
    for name, desc in items:
        if name not in known:
            errors.append(
                (
                    name,
                    "unknown sensor name"
                    + _did_you_mean(name, known)
                    + "; sensors are "
                    + ", ".join(SENSOR_NAMES)
                    + " and insoles "
                    + ", ".join(INSOLE_NAMES),
                )
            )
        elif isinstance(desc, str):
            devices[name] = {"model": desc}
        elif isinstance(desc, dict):
            devices[name] = dict(desc)
        else:
            errors.append((name, "the description must be text or an object of fields"))
    return devices, errors


def _did_you_mean(name: str, choices: tuple[str, ...] | list[str]) -> str:
    close = difflib.get_close_matches(name, list(choices), n=1, cutoff=0.6)
    return f" (did you mean {close[0]}?)" if close else ""


def _is_number(v: Any) -> bool:
    return isinstance(v, int | float) and not isinstance(v, bool) and math.isfinite(v)


def frame_runs(mask: np.ndarray) -> list[tuple[int, int]]:
    """Inclusive (first, last) frame index of each run of True in a 1-D mask."""
    d = np.diff(np.concatenate([[0], mask.astype(np.int8), [0]]))
    starts = np.flatnonzero(d == 1)
    ends = np.flatnonzero(d == -1) - 1
    return list(zip(starts.tolist(), ends.tolist(), strict=True))


def describe_runs(mask: np.ndarray) -> str:
    """'frames 30–41, 50' for a mask; the first few runs, then how many more."""
    runs = frame_runs(mask)
    parts = [f"{a}" if a == b else f"{a}–{b}" for a, b in runs[:MAX_RUNS_LISTED]]
    more = len(runs) - MAX_RUNS_LISTED
    text = "frame " if len(runs) == 1 and runs[0][0] == runs[0][1] else "frames "
    text += ", ".join(parts)
    return text + (f" and {more} more run(s)" if more > 0 else "")


class _Report:
    """Collects problems."""

    def __init__(self) -> None:
        self.problems: list[Problem] = []

    def add(self, field: str, problem: str) -> None:
        self.problems.append(Problem(field=field, problem=problem))

    def has(self, prefix: str) -> bool:
        return any(p.field == prefix or p.field.startswith(prefix + ".") for p in self.problems)


def validate(raw: dict[str, np.ndarray], meta: dict | None) -> list[Problem]:
    """Every problem of raw session arrays and metadata against format v1 (empty: valid)."""
    rep = _Report()
    rate_meta = _check_meta(meta, rep)
    arrays = {k: v for k, v in raw.items() if not k.startswith("truth_")}
    _check_names(arrays, rep)
    good = _check_shapes(arrays, rep)
    finite = _check_finite(good, rep)
    rate = _check_time(good, finite, rate_meta, rep)
    _check_duration(good, rate, rep)
    _check_values(good, finite, rep, rate)
    return rep.problems


# ---------------------------------------------------------------- metadata


def _check_meta(meta: dict | None, rep: _Report) -> float | None:
    """Check the metadata; returns a usable sample_rate_hz or None."""
    if meta is None:
        rep.add(
            "meta.subject",
            "missing: the file has no metadata; the subject's height_m (m) "
            "and mass_kg (kg) are required",
        )
        return None
    if not isinstance(meta, dict):
        rep.add("meta", f"must be a JSON object, got {type(meta).__name__}")
        return None
    for key in meta:
        if key not in META_KEYS:
            rep.add(
                f"meta.{key}",
                "unknown metadata field"
                + _did_you_mean(str(key), META_KEYS)
                + "; format v1 has "
                + ", ".join(META_KEYS)
                + " (free text goes in notes)",
            )
    _check_subject(meta.get("subject"), rep)
    rate = meta.get("sample_rate_hz")
    lo, hi = SAMPLE_RATE_RANGE_HZ
    if rate is not None and not _is_number(rate):
        rep.add("meta.sample_rate_hz", f"must be a number of samples per second, got {rate!r}")
        rate = None
    elif rate is not None and not lo <= rate <= hi:
        rep.add("meta.sample_rate_hz", f"{rate:g} Hz is outside the supported {lo:g}–{hi:g} Hz")
        rate = None
    if "devices" in meta:
        _, errors = parse_devices(meta["devices"])
        for name, msg in errors:
            rep.add(f"meta.devices.{name}" if name else "meta.devices", msg)
    if "notes" in meta and not isinstance(meta["notes"], str):
        rep.add("meta.notes", "must be text")
    if "format_version" in meta and str(meta["format_version"]) != FORMAT_VERSION:
        rep.add(
            "meta.format_version",
            f"{meta['format_version']!r} is not supported; this "
            f"platform reads format version {FORMAT_VERSION!r}",
        )
    if not rep.has("meta"):  # the models must accept what passed; report anything left
        try:
            SessionMeta.model_validate(meta)
        except ValidationError as err:
            for e in err.errors():
                rep.add("meta." + ".".join(str(x) for x in e["loc"]), e["msg"])
    return float(rate) if rate is not None else None


def _check_subject(subject: Any, rep: _Report) -> None:
    if subject is None:
        rep.add("meta.subject", "missing: the subject's height_m (m) and mass_kg (kg) are required")
        return
    if not isinstance(subject, dict):
        rep.add("meta.subject", "must be an object with height_m (m) and mass_kg (kg)")
        return
    for key in subject:
        if key not in SUBJECT_KEYS:
            rep.add(
                f"meta.subject.{key}",
                "unknown subject field"
                + _did_you_mean(str(key), SUBJECT_KEYS)
                + "; known: "
                + ", ".join(SUBJECT_KEYS),
            )
    checks = (
        ("height_m", "m", HEIGHT_RANGE_M, True, "height in metres"),
        ("mass_kg", "kg", MASS_RANGE_KG, True, "body mass in kilograms"),
        ("age", "years", AGE_RANGE_Y, False, "age in years"),
        ("foot_length_m", "m", FOOT_LENGTH_RANGE_M, False, "foot length in metres"),
    )
    for key, unit, (lo, hi), required, what in checks:
        v = subject.get(key)
        if v is None:
            if required:
                rep.add(f"meta.subject.{key}", f"missing: the subject's {what} is required")
        elif not _is_number(v):
            rep.add(f"meta.subject.{key}", f"must be a number ({what}), got {v!r}")
        elif not lo <= v <= hi:
            rep.add(
                f"meta.subject.{key}",
                f"{v:g} {unit} is implausible; expected {what} between {lo:g} and {hi:g} {unit}"
                + _unit_hint(key, v),
            )
    sex = subject.get("sex")
    if sex is not None and not isinstance(sex, str):
        rep.add("meta.subject.sex", f"must be text, got {sex!r}")


def _unit_hint(key: str, v: float) -> str:
    """A guess at the unit mix-up behind an implausible height or mass."""
    if key == "height_m" and HEIGHT_RANGE_M[0] <= v / 100 <= HEIGHT_RANGE_M[1]:
        return f" — {v:g} looks like centimetres ({v / 100:g} m)"
    if key == "mass_kg" and v > MASS_RANGE_KG[1] and v / LB_PER_KG <= MASS_RANGE_KG[1]:
        return f" — if {v:g} is in pounds, that is {v / LB_PER_KG:.1f} kg"
    return ""


# ---------------------------------------------------------------- arrays: names and shapes


def _check_names(arrays: dict[str, Any], rep: _Report) -> None:
    for name in arrays:
        if name not in ARRAYS and name != "meta":
            rep.add(
                name,
                "unknown array name"
                + _did_you_mean(name, list(ARRAYS))
                + "; format v1 arrays are "
                + ", ".join(ARRAYS)
                + " (and truth_* for ground truth)",
            )
    for name in REQUIRED:
        if name in arrays:
            continue
        if name in FROM_CELLS and "insole_pressure" in arrays:
            continue
        rep.add(name, f"missing: expected {ARRAYS[name].layout}")
    if "insole_pressure" in arrays and "insole_cells" not in arrays:
        rep.add(
            "insole_cells",
            "missing: insole_pressure needs the cell layout, " + ARRAYS["insole_cells"].layout,
        )
    if "insole_cells" in arrays and "insole_pressure" not in arrays:
        rep.add(
            "insole_pressure",
            "missing: insole_cells is given without the pressures, "
            + ARRAYS["insole_pressure"].layout,
        )


def _shape_text(shape: tuple[int, ...]) -> str:
    return "×".join(str(s) for s in shape) if shape else "a single value"


def _check_shapes(arrays: dict[str, Any], rep: _Report) -> dict[str, np.ndarray]:
    """Arrays whose type and trailing shape are right, as float64; frame counts agree or not."""
    good: dict[str, np.ndarray] = {}
    for name, spec in ARRAYS.items():
        if name not in arrays:
            continue
        arr = np.asarray(arrays[name])
        if arr.dtype.kind == "c":
            rep.add(name, "holds complex numbers; every sample must be a real number")
            continue
        if not (np.issubdtype(arr.dtype, np.number) or arr.dtype == bool):
            rep.add(name, f"must hold numbers, got values of type {arr.dtype}")
            continue
        dims = arr.shape[1:] if spec.per_frame else arr.shape  # frames may number 0
        ok = arr.ndim == len(spec.trailing) + spec.per_frame and all(
            got >= 1 if want is None else got == want
            for want, got in zip(spec.trailing, dims, strict=True)
        )
        if not ok:
            rep.add(name, f"has shape {_shape_text(arr.shape)}; expected {spec.layout}")
            continue
        good[name] = arr.astype(np.float64)
    ref = next((n for n in ARRAYS if n in good and ARRAYS[n].per_frame), None)
    if ref is not None:
        T = good[ref].shape[0]
        for name in list(good):
            if ARRAYS[name].per_frame and good[name].shape[0] != T:
                rep.add(
                    name,
                    f"has {good[name].shape[0]} frames but {ref} has {T}; every "
                    "per-sample array needs one row per sample",
                )
    if "insole_pressure" in good and "insole_cells" in good:
        k_p, k_c = good["insole_pressure"].shape[2], good["insole_cells"].shape[0]
        if k_p != k_c:
            rep.add("insole_cells", f"describes {k_c} cells but insole_pressure has {k_p}")
    return good


# ---------------------------------------------------------------- arrays: values


def _channel_masks(name: str, bad: np.ndarray) -> list[tuple[str, np.ndarray]]:
    """Per-channel frame masks of a (T, C, …) boolean array, or one mask for (T,)."""
    spec = ARRAYS[name]
    if not spec.channels:
        m = bad.reshape(bad.shape[0], -1).any(axis=1) if bad.ndim > 1 else bad
        return [("", m)]
    per = bad.reshape(bad.shape[0], bad.shape[1], -1).any(axis=2)
    return [(spec.channels[c], per[:, c]) for c in range(per.shape[1])]


def _report_frames(rep: _Report, name: str, bad: np.ndarray, what: str, extra: str = "") -> None:
    """One problem per channel with bad frames: '<n> <what> in frames a–b (channel)<extra>';
    `what` has '{s}' where its noun takes a plural s."""
    for channel, mask in _channel_masks(name, bad):
        n = int(mask.sum())
        if n:
            where = f" ({channel})" if channel else ""
            noun = what.format(s="" if n == 1 else "s")
            rep.add(name, f"{n} {noun} in {describe_runs(mask)}{where}{extra}")


def _check_finite(good: dict[str, np.ndarray], rep: _Report) -> dict[str, np.ndarray]:
    """Report NaN/inf runs; returns per-array masks of fully finite entries (last axis)."""
    finite: dict[str, np.ndarray] = {}
    for name, arr in good.items():
        ok = np.isfinite(arr)
        if name == "insole_cells":
            rows = ~ok.all(axis=1)
            if rows.any():
                rep.add(
                    name,
                    f"{int(rows.sum())} cell(s) with non-finite values (rows "
                    + ", ".join(str(i) for i in np.flatnonzero(rows)[:10])
                    + ")",
                )
            finite[name] = ok.all(axis=1)
            continue
        _report_frames(
            rep,
            name,
            ~ok,
            "non-finite sample{s}",
            " — every sample must be a number; trim or fill gaps before upload",
        )
        # vectors count as one entry (a sensor's sample); scalars stay per element
        finite[name] = ok.all(-1) if name in ("imu_ori", "imu_acc", "insole_cop") else ok
    return finite


def _check_time(
    good: dict[str, np.ndarray],
    finite: dict[str, np.ndarray],
    rate_meta: float | None,
    rep: _Report,
) -> float | None:
    """Monotonic time and a sample rate in range; returns the effective rate (Hz) or None."""
    lo, hi = SAMPLE_RATE_RANGE_HZ
    if "time" not in good:
        if rate_meta is None and not rep.has("time") and not rep.has("meta.sample_rate_hz"):
            rep.add(
                "time", "missing: give a time array (seconds) or sample_rate_hz in the metadata"
            )
        return rate_meta
    t = good["time"]
    if t.shape[0] < 2 or not finite["time"].all():
        return rate_meta
    dt = np.diff(t)
    bad = dt <= 0
    if bad.any():
        i = int(np.flatnonzero(bad)[0]) + 1
        rep.add(
            "time",
            f"not strictly increasing at {int(bad.sum())} frame(s) (first at frame "
            f"{i}: {t[i - 1]:.6g} s → {t[i]:.6g} s); time must rise with every sample",
        )
        return rate_meta
    rate = 1.0 / float(np.median(dt))
    if not lo <= rate <= hi:
        rep.add(
            "time",
            f"sample rate {rate:.4g} Hz (median spacing {1 / rate:.4g} s) is outside "
            f"the supported {lo:g}–{hi:g} Hz; is time in seconds?",
        )
        return None
    if rate_meta is not None and abs(rate_meta - rate) > RATE_MISMATCH * rate:
        rep.add(
            "meta.sample_rate_hz",
            f"{rate_meta:g} Hz disagrees with the time array "
            f"({rate:.4g} Hz); fix it or leave it out",
        )
    return rate


def _check_duration(good: dict[str, np.ndarray], rate: float | None, rep: _Report) -> None:
    ref = next((n for n in ARRAYS if n in good and ARRAYS[n].per_frame), None)
    if ref is None or rate is None:
        return
    T = good[ref].shape[0]
    seconds = T / rate
    if seconds < MIN_DURATION_S:
        rep.add(
            "time",
            f"the recording lasts {seconds:.3g} s ({T} samples at {rate:.4g} Hz); "
            f"at least {MIN_DURATION_S:g} s is needed",
        )
    elif seconds > MAX_DURATION_S:
        rep.add(
            "time",
            f"the recording lasts {seconds / 3600:.3g} h; at most "
            f"{MAX_DURATION_S / 3600:g} h per session: split it into several uploads",
        )


def _check_values(
    good: dict[str, np.ndarray], finite: dict[str, np.ndarray], rep: _Report, rate: float | None
) -> None:
    if "imu_ori" in good:
        _check_quaternions(good["imu_ori"], finite["imu_ori"], rep)
    if "imu_acc" in good:
        _check_acc(good["imu_acc"], finite["imu_acc"], rep, rate)
    if "insole_grf" in good:
        g = good["insole_grf"]
        bad = finite["insole_grf"] & (g < -GRF_TOLERANCE_N)
        low = float(np.min(np.where(bad, g, 0.0)))
        _report_frames(
            rep,
            "insole_grf",
            bad,
            "negative force sample{s}",
            f", down to {low:.4g} N; vertical force must be ≥ 0 N (beyond "
            f"−{GRF_TOLERANCE_N:g} N of sensor offset): re-zero the insole",
        )
    if "insole_cop" in good:
        c = np.abs(good["insole_cop"])
        bad = finite["insole_cop"][..., None] & (c > COP_LIMIT_M)
        peak = float(np.max(np.where(bad, c, 0.0)))
        hint = " — the values look like mm or cm" if peak > 3.0 else ""
        _report_frames(
            rep,
            "insole_cop",
            bad,
            f"sample{{s}} beyond ±{COP_LIMIT_M:g} m",
            f" (up to {peak:.4g}); expected the centre of pressure in metres in the "
            f"insole frame{hint}",
        )
    if "insole_contact" in good:
        c = good["insole_contact"]
        bad = finite["insole_contact"] & (c != 0) & (c != 1)
        if bad.any():
            vals = ", ".join(f"{v:g}" for v in np.unique(c[bad])[:5])
            _report_frames(
                rep,
                "insole_contact",
                bad,
                "sample{s} other than 0 or 1",
                f" (values {vals}); contact must be 0 (off) or 1 (on)",
            )
    if "insole_pressure" in good:
        p = good["insole_pressure"]
        bad = finite["insole_pressure"] & (p < -PRESSURE_TOLERANCE_KPA)
        _report_frames(
            rep,
            "insole_pressure",
            bad,
            "frame{s} with negative cell pressure",
            f"; pressure must be ≥ 0 kPa (beyond −{PRESSURE_TOLERANCE_KPA:g} kPa)",
        )
    if "insole_cells" in good:
        _check_cells(good["insole_cells"], finite["insole_cells"], rep)


def _check_quaternions(q: np.ndarray, ok: np.ndarray, rep: _Report) -> None:
    norm = np.linalg.norm(np.where(ok[..., None], q, 0.0), axis=-1)
    bad = ok & (np.abs(norm - 1.0) > QUAT_NORM_TOL)
    if not bad.any():
        return
    typical = float(np.median(norm[bad]))
    if typical < 1e-3:
        hint = "they are zero: no orientation was recorded"
    else:
        hint = (
            "normalise them, and check they are quaternions (w, x, y, z), not Euler "
            "angles or raw device counts"
        )
    _report_frames(
        rep,
        "imu_ori",
        bad,
        "sample{s} far from unit norm",
        f" (typical ‖q‖ {typical:.3g}; expected 1 ± {QUAT_NORM_TOL:g}): {hint}",
    )


def _check_acc(a: np.ndarray, ok: np.ndarray, rep: _Report, rate: float | None) -> None:
    mag = np.linalg.norm(np.where(ok[..., None], a, 0.0), axis=-1)
    bad = ok & (mag > ACC_LIMIT)
    peak = float(mag[bad].max()) if bad.any() else 0.0
    _report_frames(
        rep,
        "imu_acc",
        bad,
        f"sample{{s}} beyond 16 g ({ACC_LIMIT:.0f} m/s²)",
        f", up to {peak:.4g} m/s²; expected free acceleration in m/s²: check the "
        "unit (not mm/s² or cm/s²)",
    )
    gravity, in_g = [], []
    long_enough = rate is not None and a.shape[0] / rate >= G_UNIT_MIN_DURATION_S
    for s, name in enumerate(SENSOR_NAMES):
        if not ok[:, s].any():
            continue
        # Free acceleration averages to about 0 (velocity stays bounded): a steady offset the
        # size of gravity in most samples means gravity was left in.
        m = mag[ok[:, s], s]
        typical = float(np.median(m))
        steady = float(np.linalg.norm(a[ok[:, s], s].mean(axis=0))) >= 0.5 * typical
        if steady and GRAVITY_MEAN_BAND[0] <= typical <= GRAVITY_MEAN_BAND[1]:
            gravity.append(name)
        elif (
            steady
            and long_enough
            and G_UNIT_MEAN_BAND[0] <= typical <= G_UNIT_MEAN_BAND[1]
            and m.max() < 16.0
        ):
            in_g.append(name)
    if gravity:
        rep.add(
            "imu_acc",
            "acceleration is steadily about 9.8 m/s² ("
            + ", ".join(gravity)
            + "): gravity appears to be left in; imu_acc must be free acceleration in the "
            "world frame with gravity removed, m/s²",
        )
    if in_g:
        rep.add(
            "imu_acc",
            "values look like units of g with gravity left in (steadily about 1, "
            + ", ".join(in_g)
            + "); expected free acceleration in m/s²: multiply by 9.81 "
            "and remove gravity",
        )


def _check_cells(cells: np.ndarray, ok: np.ndarray, rep: _Report) -> None:
    bad_area = ok & (cells[:, 2] <= 0)
    if bad_area.any():
        rep.add(
            "insole_cells",
            f"{int(bad_area.sum())} cell(s) with area ≤ 0 (rows "
            + ", ".join(str(i) for i in np.flatnonzero(bad_area)[:10])
            + "); the third column is the cell area in m²",
        )
    far = ok & (np.abs(cells[:, :2]) > COP_LIMIT_M).any(axis=1)
    if far.any():
        rep.add(
            "insole_cells",
            f"{int(far.sum())} cell(s) placed beyond ±{COP_LIMIT_M:g} m "
            "(rows "
            + ", ".join(str(i) for i in np.flatnonzero(far)[:10])
            + "); cell x, y are metres in the insole frame",
        )
