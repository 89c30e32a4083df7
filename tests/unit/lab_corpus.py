"""A corpus of OpenSim files written the ways lab software writes them, from one shared real
recording (gaitalytics test_small: its C3D markers and its OpenSim GRF storage). Every variant
holds the same numbers (written at full precision), so each must import to the same session."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from services import lab

# Marker gaps written as empty cells in every variant: (marker, first frame, last frame).
GAPS = (("LFIN", 50, 80), ("LTHI", 120, 124), ("RFIN", 0, 10_000))


@dataclass
class TrcStyle:
    """How a lab program lays out a .trc."""

    header_sep: str = "\t"  # between header names / values
    name_pad: str = "\t\t"  # after each marker name on the name line
    trailing: str = ""  # empty cells after the last name
    num_markers_delta: int = 0  # NumMarkers wrong by this much
    newline: str = "\n"
    units: str = "mm"
    up: str = "y"
    blank_after_xyz: bool = True


@dataclass
class MotStyle:
    """How a lab program lays out a GRF .mot / .sto."""

    naming: str = "ground_force{k}_"  # force identifier prefix before v / p; {k} plate number
    torque: str = "ground_torque{k}_"
    version: int = 1
    in_degrees: str = "yes"
    sep: str = "\t"
    newline: str = "\n"
    points: bool = True  # False: no point columns, torques about the lab origin
    up: str = "y"
    sided: dict[int, str] = field(default_factory=dict)  # plate number → identifier prefix


def source(real: Path) -> tuple[lab.LabRecording, list[str], np.ndarray]:
    """The markers (with GAPS) and the GRF storage's columns and data."""
    rec = lab.read_c3d(real / "gaitalytics" / "test_small.c3d")
    for name, a, e in GAPS:
        rec.markers[name] = rec.markers[name].copy()
        rec.markers[name][a:e + 1] = np.nan
    cols, data, _ = lab.read_mot(real / "gaitalytics" / "test_small_grf.mot")
    return rec, cols, data


def trc(rec: lab.LabRecording, path: Path, st: TrcStyle) -> Path:
    """rec's markers as a .trc in style st."""
    names = list(rec.markers)
    T = rec.num_frames
    M = lab.up_rotation(st.up).T
    data = np.concatenate([rec.markers[n] @ M.T / lab.UNIT_M[st.units] for n in names], 1)
    sep = st.header_sep
    keys = ["DataRate", "CameraRate", "NumFrames", "NumMarkers", "Units", "OrigDataRate",
            "OrigDataStartFrame", "OrigNumFrames"]
    vals = [f"{rec.rate:.2f}", f"{rec.rate:.2f}", f" {T}", f"{len(names) + st.num_markers_delta}",
            st.units, f"{rec.rate:.2f}", " 1", f"{T}"]
    lines = [f"PathFileType\t4\t(X/Y/Z)\t{path.name}", sep.join(keys), sep.join(vals),
             "Frame#\tTime\t" + "".join(n + st.name_pad for n in names).rstrip("\t")
             + st.trailing,
             "\t\t" + "\t".join(f"X{i + 1}\tY{i + 1}\tZ{i + 1}" for i in range(len(names)))]
    if st.blank_after_xyz:
        lines.append("")
    for t in range(T):
        cells = ["" if not np.isfinite(v) else repr(float(v)) for v in data[t]]
        lines.append(f"{t + 1}\t{rec.t0 + t / rec.rate!r}\t" + "\t".join(cells))
    path.write_bytes((st.newline.join(lines) + st.newline).encode())
    return path


def mot(cols: list[str], data: np.ndarray, path: Path, st: MotStyle) -> Path:
    """The shared GRF storage (y up, ground_force<k>_ columns) re-written in style st."""
    M = lab.up_rotation(st.up).T @ lab.up_rotation("y")  # file y-up → the variant's axes
    idx = {c: i for i, c in enumerate(cols)}
    out_cols, out = ["time"], [data[:, idx["time"]]]
    for k in range(1, 5):
        f = data[:, [idx[f"ground_force{k}_v{a}"] for a in "xyz"]] @ M.T
        p = data[:, [idx[f"ground_force{k}_p{a}"] for a in "xyz"]] @ M.T
        tq = data[:, [idx[f"ground_torque{k}_{a}"] for a in "xyz"]] @ M.T
        pre = st.sided.get(k, st.naming.format(k=k))
        tpre = pre.replace("force", "torque")[:-1] if k in st.sided else st.torque.format(k=k)
        out_cols += [f"{pre}v{a}" for a in "xyz"]
        out.append(f)
        if st.points:
            out_cols += [f"{pre}p{a}" for a in "xyz"]
            out.append(p)
        else:  # moment about the origin: p × F plus the free torque about the vertical
            up = M @ np.array([0.0, 1.0, 0.0])
            tq = np.cross(p, f) + (tq @ up)[:, None] * up
        out_cols += [f"{tpre}{a}" for a in "xyz"]
        out.append(tq)
    table = np.column_stack(out)
    head = [path.name, f"version={st.version}", f"nRows={table.shape[0]}",
            f"nColumns={table.shape[1]}", f"inDegrees={st.in_degrees}"]
    if st.version == 2:
        head.insert(1, "DataType=double")
    lines = [*head, "endheader", st.sep.join(out_cols)]
    lines += [st.sep.join(repr(float(v)) for v in row) for row in table]
    path.write_bytes((st.newline.join(lines) + st.newline).encode())
    return path


def external_loads_xml(path: Path, plates: dict[str, str]) -> Path:
    """An OpenSim ExternalLoads .xml applying each force identifier to its body."""
    forces = "".join(
        f'<ExternalForce name="{ident}"><applied_to_body>{body}</applied_to_body>'
        "<force_expressed_in_body>ground</force_expressed_in_body>"
        f"<force_identifier>{ident}</force_identifier>"
        f"<point_identifier>{ident[:-1]}p</point_identifier></ExternalForce>"
        for ident, body in plates.items())
    path.write_text('<?xml version="1.0" encoding="UTF-8" ?>\n<OpenSimDocument Version="40000">'
                    f'<ExternalLoads name="loads"><objects>{forces}</objects>'
                    "<datafile>grf.mot</datafile></ExternalLoads></OpenSimDocument>\n")
    return path


def plate_feet(rec: lab.LabRecording, cols: list[str], data: np.ndarray) -> dict[int, int]:
    """Plate number → the foot (0 left, 1 right) whose heel is nearest its CoP at peak load,
    for the plates that are stepped on."""
    idx = {c: i for i, c in enumerate(cols)}
    M = lab.up_rotation("y")
    t = data[:, idx["time"]]
    out = {}
    for k in range(1, 5):
        fz = (data[:, [idx[f"ground_force{k}_v{a}"] for a in "xyz"]] @ M.T)[:, 2]
        if fz.max() < 100.0:
            continue
        i = int(np.argmax(fz))
        cop = data[i, [idx[f"ground_force{k}_p{a}"] for a in "xyz"]] @ M.T
        frame = int(round((t[i] - rec.t0) * rec.rate))
        d = [np.linalg.norm(rec.markers[h][frame, :2] - cop[:2]) for h in ("LHEE", "RHEE")]
        out[k] = int(np.argmin(d))
    return out


def max_difference(a: dict[str, np.ndarray], b: dict[str, np.ndarray]) -> float:
    """Largest absolute difference between two sessions' arrays (NaN must match NaN)."""
    assert sorted(a) == sorted(b)
    worst = 0.0
    for k in a:
        x, y = np.asarray(a[k], float), np.asarray(b[k], float)
        assert x.shape == y.shape, k
        assert np.array_equal(np.isnan(x), np.isnan(y)), k
        if x.size:
            worst = max(worst, float(np.nanmax(np.abs(x - y), initial=0.0)))
    return worst
