"""Lab file readers and writers: C3D (markers, force platforms, events, the lab model's angles /
moments and the subject; read with ezc3d) and OpenSim pairs (.trc markers, also written, +
.mot / .sto ground reaction forces).

Each reader returns a LabRecording in our world: marker units from the file (mm, cm, m); the
vertical axis from the file (C3D POINT:Y_SCREEN, OpenSim: y) or, failing that, from the
markers (`detect_up`: pelvis above heels); force plates resampled onto the marker clock.
"""

from __future__ import annotations

import math
import re
from pathlib import Path
from typing import Any

import numpy as np

from services.analysis.events import SIDES
from services.sensors.lab.marker_set import PELVIS_ROLES, MarkerSet, choose_marker_set
from services.sensors.lab.recording import (
    IC,
    TO,
    UNIT_M,
    LabImportError,
    LabRecording,
    Plate,
    _to_world,
    up_rotation,
)


def detect_up(markers: dict[str, np.ndarray], ms: MarkerSet) -> str:
    """The file's vertical axis: the axis (and sign) along which the pelvis (or the mean of all
    markers) lies farthest from the heels."""
    heels = [ms.resolve(markers, f"{s}_heel") for s in SIDES]
    heels = [h for h in heels if h is not None]
    top = [ms.resolve(markers, r) for r in PELVIS_ROLES]
    top = [t for t in top if t is not None]
    if not heels:
        raise LabImportError("cannot tell the vertical axis: no heel markers; pass up=")
    upper = (np.nanmean(top, axis=0) if top
             else np.nanmean(list(markers.values()), axis=0))
    d = np.nanmean(upper - np.nanmean(heels, axis=0), axis=0)
    k = int(np.argmax(np.abs(d)))
    return ("" if d[k] > 0 else "-") + "xyz"[k]


def _c3d_labels(point: dict) -> list[str]:
    labels = list(point["LABELS"]["value"])
    for k in sorted(key for key in point if re.fullmatch(r"LABELS\d+", key)):
        labels += list(point[k]["value"])
    return [str(s).strip() for s in labels]


def read_c3d(path: str | Path, up: str | None = None) -> LabRecording:
    """Read a C3D file (markers, force platforms, events, lab model outputs, subject)."""
    import ezc3d

    path = Path(path)
    if not path.is_file():
        raise LabImportError(f"{path}: no such file")
    try:
        c = ezc3d.c3d(str(path), extract_forceplat_data=True)
    except Exception as e:  # ezc3d raises plain RuntimeErrors for damaged files
        raise LabImportError(f"{path}: not a readable C3D file ({e})") from None
    p = c["parameters"]
    point = p["POINT"]
    rate = float(np.ravel(point["RATE"]["value"])[0])
    units = str(point.get("UNITS", {}).get("value", ["mm"])[0]).strip().lower() or "mm"
    if units not in UNIT_M:
        raise LabImportError(f"{path}: POINT:UNITS {units!r} is not one of mm, cm, m")
    labels = _c3d_labels(point)
    pts = np.asarray(c["data"]["points"][:3], dtype=np.float64)  # (3, N, T)
    res = np.asarray(c["data"]["meta_points"]["residuals"][0])
    pts[:, res < 0] = np.nan
    groups = {k: set(point[k]["value"]) for k in ("ANGLES", "MOMENTS", "FORCES", "POWERS")
              if k in point}
    model = set().union(*groups.values()) if groups else set()
    raw = {n: pts[:, i].T for i, n in enumerate(labels) if n and n not in model}
    outputs = {n: pts[:, i].T.copy() for i, n in enumerate(labels) if n in model}
    y_screen = str(point.get("Y_SCREEN", {}).get("value", [""])[0]).strip().upper()
    if up is None and re.fullmatch(r"[+-]?[XYZ]", y_screen):
        up = y_screen.lstrip("+").lower()
    rec = LabRecording(rate=rate, markers={}, source=str(path),
                       marker_set_hint=" ".join(p.get("SUBJECTS", {}).get(
                           "MARKER_SETS", {}).get("value", [])))
    scale = UNIT_M[units]
    rec.markers = {n: v * scale for n, v in raw.items()}
    if up is None:
        up = detect_up(rec.markers, choose_marker_set(rec))
    M = up_rotation(up)
    rec.up = up
    rec.markers = {n: _to_world(v, M) for n, v in rec.markers.items()}
    for n, v in outputs.items():
        rec.outputs[n] = v  # angles (deg) and moments stay in the lab model's own frames
    mu = str(point.get("MOMENT_UNITS", {}).get("value", ["Nmm"])[0]).strip().lower()
    rec.moment_scale = 0.001 if mu.startswith("nmm") else 1.0
    proc = p.get("PROCESSING", {})
    rec.parameters = {k: float(np.ravel(v["value"])[0]) for k, v in proc.items()
                      if k != "__METADATA__" and np.size(v.get("value", [])) >= 1
                      and np.issubdtype(np.asarray(v["value"]).dtype, np.number)}
    if rec.parameters.get("Bodymass", 0) > 0:
        rec.mass_kg = rec.parameters["Bodymass"]
    if rec.parameters.get("Height", 0) > 0:
        h = rec.parameters["Height"]
        rec.height_m = h / 1000.0 if h > 3.0 else h
    t0 = c["header"]["points"]["first_frame"] / rate
    rec.t0 = float(t0)
    ev = p.get("EVENT", {})
    if "TIMES" in ev and int(np.ravel(ev.get("USED", {"value": [0]})["value"])[0]) > 0:
        times = np.asarray(ev["TIMES"]["value"], dtype=float)
        for k, (ctx, lab) in enumerate(zip(ev["CONTEXTS"]["value"], ev["LABELS"]["value"],
                                           strict=False)):
            side = {"left": 0, "right": 1}.get(str(ctx).strip().lower())
            kind = {"foot strike": IC, "foot off": TO}.get(str(lab).strip().lower())
            if side is None or kind is None:
                continue
            t = 60.0 * times[0, k] + times[1, k] - t0
            rec.events.append((float(t), side, kind))
    rec.events.sort()
    for i, pl in enumerate(c["data"]["platform"]):
        pscale = UNIT_M.get(str(pl["unit_position"]).strip().lower(), 0.001)
        force = _to_world(np.asarray(pl["force"]).T, M)
        cop = _to_world(np.asarray(pl["center_of_pressure"]).T * pscale, M)
        corners = _to_world(np.asarray(pl["corners"]).T * pscale, M)
        arate = float(np.ravel(p["ANALOG"]["RATE"]["value"])[0])
        rec.plates.append(Plate(force=force, cop=cop, rate=arate, corners=corners,
                                name=f"plate {i + 1}"))
    return rec


def read_trc(path: str | Path) -> tuple[np.ndarray, dict[str, np.ndarray], str]:
    """An OpenSim .trc file: times (T,), markers {name: (T, 3)} in the file's units and axes,
    and the units."""
    path = Path(path)
    if not path.is_file():
        raise LabImportError(f"{path}: no such file")
    lines = path.read_text(errors="replace").splitlines()
    if len(lines) < 6 or not lines[0].startswith("PathFileType"):
        raise LabImportError(f"{path}: not a .trc file (no PathFileType header)")
    keys = lines[1].split("\t")
    vals = lines[2].split("\t")
    header = dict(zip([k.strip() for k in keys], [v.strip() for v in vals], strict=False))
    units = header.get("Units", "mm").lower()
    if units not in UNIT_M:
        raise LabImportError(f"{path}: Units {units!r} is not one of mm, cm, m")
    names = [n.strip() for n in lines[3].split("\t")[2:]]
    markers_names = [n for n in names[::3]]
    rows = [ln for ln in lines[5:] if ln.strip()]
    try:
        data = np.array([[float(x) if x.strip() else np.nan for x in r.split("\t")]
                         for r in rows])
    except ValueError as e:
        raise LabImportError(f"{path}: unreadable numbers in the data ({e})") from None
    if data.ndim != 2 or data.shape[1] < 2 + 3 * len(markers_names):
        raise LabImportError(f"{path}: {data.shape[1] if data.ndim == 2 else 0} columns for "
                             f"{len(markers_names)} markers")
    times = data[:, 1]
    markers = {n: data[:, 2 + 3 * i: 5 + 3 * i] for i, n in enumerate(markers_names) if n}
    return times, markers, units


def trc_text(markers: dict[str, np.ndarray], rate: float, *, name: str = "markers.trc",
             t0: float = 0.0, units: str = "mm", up: str = "y") -> str:
    """Markers {name: (T, 3) m, our world} as OpenSim .trc text in `units` with vertical axis
    `up` (OpenSim's own: y); NaN samples are left empty."""
    if units not in UNIT_M:
        raise LabImportError(f"units {units!r} is not one of mm, cm, m")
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
    """An OpenSim Storage (.mot / .sto): column names, data (N, C) and the header fields."""
    path = Path(path)
    if not path.is_file():
        raise LabImportError(f"{path}: no such file")
    lines = path.read_text(errors="replace").splitlines()
    try:
        end = next(i for i, ln in enumerate(lines) if ln.strip().lower() == "endheader")
    except StopIteration:
        raise LabImportError(f"{path}: not an OpenSim storage (no 'endheader' line)") from None
    header = {}
    for ln in lines[:end]:
        if "=" in ln:
            k, v = ln.split("=", 1)
            header[k.strip()] = v.strip()
    cols = [c.strip() for c in lines[end + 1].split("\t") if c.strip()]
    try:
        data = np.loadtxt(lines[end + 2:], ndmin=2)
    except ValueError as e:
        raise LabImportError(f"{path}: unreadable numbers in the data ({e})") from None
    if data.shape[1] < len(cols):
        raise LabImportError(f"{path}: {data.shape[1]} data columns for {len(cols)} names")
    return cols, data[:, :len(cols)], header


def _mot_plates(cols: list[str], data: np.ndarray, M: np.ndarray,
                times: np.ndarray) -> list[Plate]:
    """Force plates from an OpenSim GRF storage: each <prefix>_v{x,y,z} with <prefix>_p{x,y,z}
    (force N, point of application m) is one plate."""
    names = {c: i for i, c in enumerate(cols)}
    rate = (len(times) - 1) / (times[-1] - times[0]) if len(times) > 1 else 1.0
    plates = []
    for pre in sorted({c[:-3] for c in cols if re.search(r"_v[xyz]$", c)}):
        vcols = [f"{pre}_v{a}" for a in "xyz"]
        pcols = [f"{pre}_p{a}" for a in "xyz"]
        if all(c in names for c in vcols + pcols):
            plates.append(Plate(force=_to_world(data[:, [names[c] for c in vcols]], M),
                                cop=_to_world(data[:, [names[c] for c in pcols]], M),
                                rate=rate, name=pre))
    return plates


def read_opensim(trc: str | Path, mot: str | Path, up: str | None = None) -> LabRecording:
    """An OpenSim pair: .trc markers (units from its header) and a .mot GRF storage (N, m).
    OpenSim files are y up unless `up` says otherwise."""
    times, markers, units = read_trc(trc)
    cols, data, _ = read_mot(mot)
    if "time" not in cols:
        raise LabImportError(f"{mot}: no 'time' column")
    up = up or "y"
    M = up_rotation(up)
    good = np.isfinite(times)
    if good.sum() < 2:
        raise LabImportError(f"{trc}: fewer than two time stamps")
    rate = float((good.sum() - 1) / (times[good][-1] - times[good][0]))
    scale = UNIT_M[units]
    rec = LabRecording(rate=rate, markers={n: _to_world(v * scale, M) for n, v in
                                           markers.items()},
                       source=f"{trc} + {mot}", up=up, t0=float(times[good][0]))
    mt = data[:, cols.index("time")]
    t0 = rec.t0
    plates = _mot_plates(cols, data, M, mt)
    if not plates:
        raise LabImportError(f"{mot}: no force columns (<name>_v{{x,y,z}} with _p{{x,y,z}})")
    for pl in plates:  # resample onto the marker clock, sample 0 at the first marker frame
        n = int(math.floor((mt[-1] - t0) * pl.rate + 1e-6)) + 1
        grid = t0 + np.arange(max(n, 1)) / pl.rate
        pl.force = np.stack([np.interp(grid, mt, pl.force[:, k], left=0, right=0)
                             for k in range(3)], -1)
        pl.cop = np.stack([np.interp(grid, mt, pl.cop[:, k]) for k in range(3)], -1)
    rec.plates = plates
    return rec
