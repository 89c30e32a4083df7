"""Lab file readers and writers: C3D (markers, force platforms, events, the lab model's angles /
moments and the subject; read with ezc3d) and OpenSim pairs (.trc markers, also written, +
.mot / .sto ground reaction forces, + an optional ExternalLoads .xml; in `opensim`, re-exported
here).

Each reader returns a LabRecording in our world: marker units from the file (mm, cm, m); the
vertical axis from the file (C3D POINT:Y_SCREEN, OpenSim: y) or, failing that, from the
markers (`detect_up`: pelvis above heels); force plates resampled onto the marker clock.
"""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np

from services.analysis.events import SIDES
from services.formats.axes import UNIT_M, to_world, up_rotation
from services.formats.opensim import read_mot, read_trc, trc_text, write_trc
from services.lab.marker_set import PELVIS_ROLES, MarkerSet, choose_marker_set
from services.lab.opensim import external_loads, mot_plates, read_opensim
from services.lab.recording import IC, TO, LabImportError, LabRecording, Plate

__all__ = ["detect_up", "external_loads", "mot_plates", "read_c3d", "read_mot", "read_opensim",
           "read_trc", "trc_text", "write_trc"]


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
    rec.markers = {n: to_world(v, M) for n, v in rec.markers.items()}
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
        force = to_world(np.asarray(pl["force"]).T, M)
        cop = to_world(np.asarray(pl["center_of_pressure"]).T * pscale, M)
        corners = to_world(np.asarray(pl["corners"]).T * pscale, M)
        arate = float(np.ravel(p["ANALOG"]["RATE"]["value"])[0])
        rec.plates.append(Plate(force=force, cop=cop, rate=arate, corners=corners,
                                name=f"plate {i + 1}"))
    return rec
