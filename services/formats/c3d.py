"""C3D files (through ezc3d), read and written in one place, in the file's own axes and units.

`read_c3d` returns what a C3D holds (`C3dFile`): the marker points in metres, the lab model's
output points (the labels POINT:ANGLES / MOMENTS / FORCES / POWERS name) kept raw, POINT:Y_SCREEN,
the numeric PROCESSING values, the events and the force platforms as ezc3d computes them.
`write_c3d` writes points, analog channels, type-2 force platforms (six channels each, in the
order given: Fx Fy Fz Mx My Mz), events and extra parameters. Turning either into our world
(z up) is the caller's (`services.formats.axes`).
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from services.formats.axes import UNIT_M, FormatError

MODEL_GROUPS = ("ANGLES", "MOMENTS", "FORCES", "POWERS")


@dataclass
class C3dEvent:
    """One event: time (s on the file's clock), context ("Left", "Right", …), label."""

    time: float
    context: str
    label: str
    icon_id: int = 0


@dataclass
class C3dPlatform:
    """One force platform as ezc3d reads it: force (N, 3) N, centre of pressure (N, 3) m,
    corners (4, 3) m, at the analog rate."""

    force: np.ndarray
    cop: np.ndarray
    corners: np.ndarray
    rate: float


@dataclass
class C3dFile:
    """What a C3D holds, in the file's axes; markers in metres, model outputs as stored."""

    rate: float
    markers: dict[str, np.ndarray]  # label -> (T, 3) m, NaN where the residual is negative
    outputs: dict[str, np.ndarray] = field(default_factory=dict)  # model points, raw
    y_screen: str = ""  # POINT:Y_SCREEN, upper case ("+Z", "Y", …; "" when absent)
    moment_units: str = "nmm"  # POINT:MOMENT_UNITS, lower case
    parameters: dict[str, float] = field(default_factory=dict)  # numeric PROCESSING values
    marker_sets: str = ""  # SUBJECTS:MARKER_SETS joined by spaces
    t0: float = 0.0  # the first point frame's time, s
    events: list[C3dEvent] = field(default_factory=list)
    platforms: list[C3dPlatform] = field(default_factory=list)


def _labels(point: dict) -> list[str]:
    labels = list(point["LABELS"]["value"])
    for k in sorted(key for key in point if re.fullmatch(r"LABELS\d+", key)):
        labels += list(point[k]["value"])
    return [str(s).strip() for s in labels]


def _events(p: dict) -> list[C3dEvent]:
    ev = p.get("EVENT", {})
    if "TIMES" not in ev or int(np.ravel(ev.get("USED", {"value": [0]})["value"])[0]) <= 0:
        return []
    times = np.asarray(ev["TIMES"]["value"], dtype=float)
    return [C3dEvent(float(60.0 * times[0, k] + times[1, k]), str(ctx).strip(), str(lab).strip())
            for k, (ctx, lab) in enumerate(zip(ev["CONTEXTS"]["value"], ev["LABELS"]["value"],
                                               strict=False))]


def read_c3d(path: str | Path) -> C3dFile:
    """Read a C3D file; a missing or damaged file or unknown POINT:UNITS is a FormatError."""
    import ezc3d

    path = Path(path)
    if not path.is_file():
        raise FormatError(f"{path}: no such file")
    try:
        c = ezc3d.c3d(str(path), extract_forceplat_data=True)
    except Exception as e:  # ezc3d raises plain RuntimeErrors for damaged files
        raise FormatError(f"{path}: not a readable C3D file ({e})") from None
    p = c["parameters"]
    point = p["POINT"]
    rate = float(np.ravel(point["RATE"]["value"])[0])
    units = str(point.get("UNITS", {}).get("value", ["mm"])[0]).strip().lower() or "mm"
    if units not in UNIT_M:
        raise FormatError(f"{path}: POINT:UNITS {units!r} is not one of mm, cm, m")
    labels = _labels(point)
    pts = np.asarray(c["data"]["points"][:3], dtype=np.float64)  # (3, N, T)
    res = np.asarray(c["data"]["meta_points"]["residuals"][0])
    pts[:, res < 0] = np.nan
    groups = [set(point[k]["value"]) for k in MODEL_GROUPS if k in point]
    model = set().union(*groups) if groups else set()
    scale = UNIT_M[units]
    proc = p.get("PROCESSING", {})
    out = C3dFile(
        rate=rate,
        markers={n: pts[:, i].T * scale for i, n in enumerate(labels) if n and n not in model},
        outputs={n: pts[:, i].T.copy() for i, n in enumerate(labels) if n in model},
        y_screen=str(point.get("Y_SCREEN", {}).get("value", [""])[0]).strip().upper(),
        moment_units=str(point.get("MOMENT_UNITS", {}).get("value", ["Nmm"])[0]).strip().lower(),
        parameters={k: float(np.ravel(v["value"])[0]) for k, v in proc.items()
                    if k != "__METADATA__" and np.size(v.get("value", [])) >= 1
                    and np.issubdtype(np.asarray(v["value"]).dtype, np.number)},
        marker_sets=" ".join(p.get("SUBJECTS", {}).get("MARKER_SETS", {}).get("value", [])),
        t0=float(c["header"]["points"]["first_frame"] / rate),
        events=_events(p))
    for pl in c["data"]["platform"]:
        pscale = UNIT_M.get(str(pl["unit_position"]).strip().lower(), 0.001)
        out.platforms.append(C3dPlatform(
            force=np.asarray(pl["force"]).T, cop=np.asarray(pl["center_of_pressure"]).T * pscale,
            corners=np.asarray(pl["corners"]).T * pscale,
            rate=float(np.ravel(p["ANALOG"]["RATE"]["value"])[0])))
    return out


@dataclass
class C3dAnalogs:
    """Analog channels to write: labels, (C, N) values at `rate`, one unit per channel, and the
    corners (4, 3, in point units) of each type-2 platform; platform k reads channels
    6k+1 … 6k+6 (Fx Fy Fz Mx My Mz, plate axes = the file's axes)."""

    rate: float
    labels: list[str]
    values: np.ndarray
    units: list[str]
    plate_corners: list[np.ndarray] = field(default_factory=list)


def _write_analogs(c: object, a: C3dAnalogs) -> None:
    params = c["parameters"]  # type: ignore[index]
    params["ANALOG"]["RATE"]["value"] = [a.rate]
    params["ANALOG"]["LABELS"]["value"] = tuple(a.labels)
    params["ANALOG"]["UNITS"]["value"] = list(a.units)
    c["data"]["analogs"] = np.asarray(a.values)[None]  # type: ignore[index]
    if not a.plate_corners:
        return
    n = len(a.plate_corners)
    fp = params["FORCE_PLATFORM"]
    fp["USED"]["value"] = [n]
    fp["TYPE"]["value"] = [2] * n
    fp["ZERO"]["value"] = [1, 0]
    fp["CORNERS"]["value"] = np.stack([np.asarray(k).T for k in a.plate_corners], -1)
    fp["ORIGIN"]["value"] = np.zeros((3, n))
    fp["CHANNEL"]["value"] = np.arange(1, 6 * n + 1).reshape(n, 6).T


def write_c3d(path: str | Path, rate: float, points: dict[str, np.ndarray], *,
              units: str = "mm", point_params: dict[str, list] | None = None,
              analogs: C3dAnalogs | None = None, events: list[C3dEvent] | None = None,
              params: dict[str, dict[str, list]] | None = None) -> Path:
    """Write a C3D: `points` label -> (T, 3) in `units`; `point_params` extra POINT parameters
    (ANGLES, ANGLE_UNITS, Y_SCREEN, …); `params` further groups ({"PROCESSING": {"Height":
    [mm]}}), written after the events."""
    import ezc3d

    names = list(points)
    T = next(iter(points.values())).shape[0] if points else 0
    pts = np.ones((4, len(names), T))
    if names:
        pts[:3] = np.stack([points[k] for k in names], 1).transpose(2, 1, 0)
    c = ezc3d.c3d()
    c["parameters"]["POINT"]["RATE"]["value"] = [rate]
    c["parameters"]["POINT"]["LABELS"]["value"] = tuple(names)
    c["parameters"]["POINT"]["UNITS"]["value"] = [units]
    for key, value in (point_params or {}).items():
        c.add_parameter("POINT", key, value)
    c["data"]["points"] = pts
    if analogs is not None:
        _write_analogs(c, analogs)
    for e in events or []:
        c.add_event(time=[0, float(e.time)], context=e.context, label=e.label,
                    icon_id=e.icon_id)
    for group, values in (params or {}).items():
        for key, value in values.items():
            c.add_parameter(group, key, value)
    c.write(str(path))
    return Path(path)
