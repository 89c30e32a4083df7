"""Lab file readers and writers: C3D (markers, force platforms, events, the lab model's angles /
moments and the subject; the file itself read by services.formats.c3d) and OpenSim pairs (.trc
markers, also written, + .mot / .sto ground reaction forces, + an optional ExternalLoads .xml;
in `opensim`, re-exported here).

Each reader returns a LabRecording in our world: marker units from the file (mm, cm, m); the
vertical axis from the file (C3D POINT:Y_SCREEN, OpenSim: y) or, failing that, from the
markers (`detect_up`: pelvis above heels); force plates resampled onto the marker clock.
"""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np

from services.analysis.events import SIDES
from services.formats import c3d
from services.formats.axes import to_world, up_rotation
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


def read_c3d(path: str | Path, up: str | None = None) -> LabRecording:
    """Read a C3D file (markers, force platforms, events, lab model outputs, subject)."""
    f = c3d.read_c3d(path)
    if up is None and re.fullmatch(r"[+-]?[XYZ]", f.y_screen):
        up = f.y_screen.lstrip("+").lower()
    rec = LabRecording(rate=f.rate, markers=f.markers, source=str(Path(path)),
                       marker_set_hint=f.marker_sets)
    if up is None:
        up = detect_up(rec.markers, choose_marker_set(rec))
    M = up_rotation(up)
    rec.up = up
    rec.markers = {n: to_world(v, M) for n, v in rec.markers.items()}
    rec.outputs = f.outputs  # angles (deg) and moments stay in the lab model's own frames
    rec.moment_scale = 0.001 if f.moment_units.startswith("nmm") else 1.0
    rec.parameters = f.parameters
    if rec.parameters.get("Bodymass", 0) > 0:
        rec.mass_kg = rec.parameters["Bodymass"]
    if rec.parameters.get("Height", 0) > 0:
        h = rec.parameters["Height"]
        rec.height_m = h / 1000.0 if h > 3.0 else h
    rec.t0 = f.t0
    for e in f.events:
        side = {"left": 0, "right": 1}.get(e.context.lower())
        kind = {"foot strike": IC, "foot off": TO}.get(e.label.lower())
        if side is not None and kind is not None:
            rec.events.append((e.time - f.t0, side, kind))
    rec.events.sort()
    for i, pl in enumerate(f.platforms):
        rec.plates.append(Plate(force=to_world(pl.force, M), cop=to_world(pl.cop, M),
                                rate=pl.rate, corners=to_world(pl.corners, M),
                                name=f"plate {i + 1}"))
    return rec
