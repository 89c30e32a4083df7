"""Session format v1 (DESIGN §5): the schema of arrays and metadata. The sensor and insole
names, the arrays (`ARRAYS`: trailing shape, layout, channels), the limits every check uses, and
the pydantic models `Subject` and `SessionMeta`, which enforce the same limits as
`services.sensors.validation.validate`, so metadata that passes it always builds a `SessionMeta`.
"""

from __future__ import annotations

import difflib
import math
from dataclasses import dataclass
from typing import Any, Literal

from pydantic import BaseModel, ConfigDict, Field, field_validator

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
                    + did_you_mean(name, known)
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


def did_you_mean(name: str, choices: tuple[str, ...] | list[str]) -> str:
    close = difflib.get_close_matches(name, list(choices), n=1, cutoff=0.6)
    return f" (did you mean {close[0]}?)" if close else ""


def is_number(v: Any) -> bool:
    return isinstance(v, int | float) and not isinstance(v, bool) and math.isfinite(v)


class Report:
    """Collects problems."""

    def __init__(self) -> None:
        self.problems: list[Problem] = []

    def add(self, field: str, problem: str) -> None:
        self.problems.append(Problem(field=field, problem=problem))

    def has(self, prefix: str) -> bool:
        return any(p.field == prefix or p.field.startswith(prefix + ".") for p in self.problems)
