"""OpenSim files as OpenSim, Mokka and the lab software that writes them lay them out: .trc
markers (also written), .mot / .sto storages of ground reaction forces, and the ExternalLoads
.xml that assigns force columns to feet.

.trc: header values separated by any run of tabs or spaces; marker names are the non-empty
cells of the name line (trailing empty cells and runs of tabs ignored); the number of markers
is what the data rows hold (NumMarkers or the name line disagreeing is a warning, not an
error); empty cells are missing samples (NaN); CRLF or LF; Units mm, cm or m.

.mot / .sto: OpenSim Storage versions 1 and 2 (key=value header lines up to `endheader`,
`inDegrees` read and kept; forces are never angles), columns separated by tabs or spaces.
Force columns follow OpenSim's ExternalForce identifiers: a plate is `<id>v{x,y,z}` with
`<id>p{x,y,z}` (N, m) — `ground_force_vx`, `1_ground_force_vx`, `ground_force1_vx`,
`r_ground_force_vx` … — and optional torques `<torque id>{x,y,z}`. Without point columns the
torques are moments about the lab origin and the CoP on the floor (vertical coordinate 0)
follows from them. A plate whose identifier starts with `r_` / `l_` (or `right` / `left`), or
that an ExternalLoads .xml applies to a right or left body (`calcn_r`, `foot_l`, …), carries
that foot only.
"""

from __future__ import annotations

import math
import re
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np

from services.formats.axes import UNIT_M, to_world, up_rotation
from services.formats.opensim import read_mot, read_trc
from services.lab.recording import LabImportError, LabRecording, Plate

MIN_FZ_FOR_COP_N = 1.0  # CoP from torques only where the vertical force is above this


def external_loads(path: str | Path) -> dict[str, int]:
    """An OpenSim ExternalLoads .xml: force identifier → side (0 left, 1 right) for each
    ExternalForce applied to a left or right body."""
    path = Path(path)
    if not path.is_file():
        raise LabImportError(f"{path}: no such file")
    try:
        root = ET.parse(path).getroot()
    except ET.ParseError as e:
        raise LabImportError(f"{path}: not valid XML ({e})") from None
    out: dict[str, int] = {}
    for ef in root.iter("ExternalForce"):
        body = (ef.findtext("applied_to_body") or "").strip()
        ident = (ef.findtext("force_identifier") or "").strip()
        side = _side_of(body, suffix=True)
        if not ident or side is None:
            raise LabImportError(f"{path}: ExternalForce {ef.get('name')!r} needs a "
                                 "force_identifier and a left or right applied_to_body "
                                 f"(got {ident!r}, {body!r})")
        out[ident] = side
    if not out:
        raise LabImportError(f"{path}: no ExternalForce entries")
    return out


def _side_of(name: str, suffix: bool = False) -> int | None:
    """0 / 1 for a left / right name (`l_…`, `left…`; with suffix also `…_l`, `…_r`)."""
    n = name.lower()
    if re.match(r"(l_|left)", n) or (suffix and re.search(r"(_l|left)$", n)):
        return 0
    if re.match(r"(r_|right)", n) or (suffix and re.search(r"(_r|right)$", n)):
        return 1
    return None


def _torque_id(force_id: str) -> str:
    return force_id.replace("force", "torque")[:-1] if force_id.endswith("v") else ""


def mot_plates(cols: list[str], data: np.ndarray, M: np.ndarray, times: np.ndarray,
               sides: dict[str, int] | None = None, source: str = "") -> list[Plate]:
    """Force plates from an OpenSim GRF storage (see the module docstring); `sides` maps a
    force identifier to the foot it carries (from external_loads)."""
    names = {c: i for i, c in enumerate(cols)}
    rate = (len(times) - 1) / (times[-1] - times[0]) if len(times) > 1 else 1.0
    plates = []
    ids = sorted({c[:-1] for c in cols if re.search(r"v[xyz]$", c)
                  if all(f"{c[:-1]}{a}" in names for a in "xyz")})
    for fid in ids:
        force = to_world(data[:, [names[f"{fid}{a}"] for a in "xyz"]], M)
        pid = fid[:-1] + "p"
        tid = _torque_id(fid)
        if all(f"{pid}{a}" in names for a in "xyz"):
            cop = to_world(data[:, [names[f"{pid}{a}"] for a in "xyz"]], M)
        elif tid and all(f"{tid}{a}" in names for a in "xyz"):
            moment = to_world(data[:, [names[f"{tid}{a}"] for a in "xyz"]], M)
            cop = np.zeros_like(force)
            fz = force[:, 2]
            ok = np.abs(fz) > MIN_FZ_FOR_COP_N
            cop[ok, 0] = -moment[ok, 1] / fz[ok]
            cop[ok, 1] = moment[ok, 0] / fz[ok]
        else:
            raise LabImportError(f"{source}: force columns {fid}x/y/z have neither point "
                                 f"columns {pid}x/y/z nor torque columns {tid or '?'}x/y/z")
        side = sides[fid] if sides and fid in sides else _side_of(fid)
        plates.append(Plate(force=force, cop=cop, rate=rate, name=fid, side=side))
    return plates


def read_opensim(trc: str | Path, mot: str | Path, up: str | None = None,
                 loads: str | Path | None = None) -> LabRecording:
    """An OpenSim pair: .trc markers (units from its header) and a .mot / .sto GRF storage (N,
    m), optionally with an ExternalLoads .xml assigning plates to feet. The vertical axis is
    `up`, else found from the markers (OpenSim's own is y)."""
    from services.lab.marker_set import choose_marker_set
    from services.lab.readers import detect_up

    warnings: list[str] = []
    times, markers, units = read_trc(trc, warnings)
    cols, data, _ = read_mot(mot)
    if "time" not in cols:
        raise LabImportError(f"{mot}: no 'time' column")
    good = np.isfinite(times)
    if good.sum() < 2:
        raise LabImportError(f"{trc}: fewer than two time stamps")
    rate = float((good.sum() - 1) / (times[good][-1] - times[good][0]))
    scale = UNIT_M[units]
    rec = LabRecording(rate=rate, markers={n: v * scale for n, v in markers.items()},
                       source=f"{trc} + {mot}", t0=float(times[good][0]), warnings=warnings)
    if up is None:
        up = detect_up(rec.markers, choose_marker_set(rec))
    M = up_rotation(up)
    rec.up = up
    rec.markers = {n: to_world(v, M) for n, v in rec.markers.items()}
    mt = data[:, cols.index("time")]
    sides = external_loads(loads) if loads is not None else None
    plates = mot_plates(cols, data, M, mt, sides, str(mot))
    if not plates:
        raise LabImportError(f"{mot}: no force columns (<name>_v{{x,y,z}} with _p{{x,y,z}})")
    if sides:
        unknown = sorted(set(sides) - {p.name for p in plates})
        if unknown:
            raise LabImportError(f"{loads}: force identifiers {', '.join(unknown)} are not "
                                 f"columns of {Path(mot).name}")
    t0 = rec.t0
    for pl in plates:  # resample onto the marker clock, sample 0 at the first marker frame
        n = int(math.floor((mt[-1] - t0) * pl.rate + 1e-6)) + 1
        grid = t0 + np.arange(max(n, 1)) / pl.rate
        pl.force = np.stack([np.interp(grid, mt, pl.force[:, k], left=0, right=0)
                             for k in range(3)], -1)
        pl.cop = np.stack([np.interp(grid, mt, pl.cop[:, k]) for k in range(3)], -1)
    rec.plates = plates
    return rec
