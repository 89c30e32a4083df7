"""Gait-lab recordings → session v1 files: virtual wearables from markers and force plates,
with the lab's own measurements as truth_* arrays.

Sources: C3D (markers, force platforms, events, the lab model's angles / moments; read with
ezc3d) and OpenSim pairs (.trc markers + .mot ground reaction forces). Marker names map to
roles (left_asis, left_knee, …) through the YAML files in marker_sets/ (users add their own).

Units and axes: marker units from the file (mm, cm, m); the vertical axis from the file
(C3D POINT:Y_SCREEN, OpenSim: y) or, failing that, from the markers (pelvis above heels); the
data is turned into our world (z up, right-handed) by an axis permutation.

From the markers, at the lab's rate: joint centres (hip: Harrington et al. 2007 regression on
the pelvis; knee / ankle: the lab model's centres, else the epicondyle / malleolus midpoint,
else Plug-in Gait's chord construction with the knee / ankle width), segment frames from
marker triads (pelvis ASIS/PSIS, thigh and shank about the knee axis, foot heel→toe levelled
flat at mid-stance (`flat_foot`), thorax, head, upper arm and forearm with the wrist bar),
each as the rotation of the SMPL body from its rest pose. Then, resampled to 60 Hz:

* foot IMUs: the foot frame; free acceleration of the ankle centre by double differentiation
  (synth.second_difference, the training data's ±4-frame stride);
* wrist IMUs: the forearm frame and the wrist centre (midpoint of the wrist markers) when the
  file has arm markers, calibrated like a real watch onto the model's arm (`calibrate_to`:
  with no standing trial in a lab file, the constant mounting rotation is taken from the
  whole recording's mean pose). Without them (lower-limb sets) the wrists are SYNTHESISED:
  the arms of the procedural generator's upper-body model (services.motion.upper_body) hung
  on the measured pelvis, swinging in the sagittal plane with the shoulder flexion at ARM_SWING_GAIN
  times the opposite hip's flexion about its mean; devices metadata marks them synthetic;
* insoles: where a force plate carries one foot (its CoP within PLATE_FOOT_M of that foot's
  heel–toe line and the other foot clear of it), that plate's vertical force, its CoP in the
  insole frame and contact from the force; elsewhere (steps off the plates) a model: contact
  from the markers (Zeni et al. 2008: heel farthest ahead of the sacrum = initial contact, toe
  farthest behind = toe off; and wherever the foot stands still), vertical force m·(g + a_z)
  of the lab's centre of mass (or of the pelvis) shared between the feet by synth.split_grf,
  CoP rolling heel→toe (synth.insole_cop).

A treadmill (the stance foot moving backward faster than TREADMILL_SPEED) is turned into its
overground equivalent: every position gets −v_belt·t (accelerations, hence the IMUs, are
unchanged), so trajectories, speed and stride length read as over ground.

truth_* arrays (60 Hz unless noted): truth_root_pos (T, 3) the SMPL pelvis joint;
truth_joint_pos (T, 24, 3) the marker joint centres (pelvis, hips, knees, ankles; shoulders,
elbows, wrists with arm markers), NaN for joints markers do not give; truth_joint_quat
(T, 24, 4) local rotations of the marker segments (model parts for the rest); truth_contact
(T, 2) from the lab's events (else the plates / markers); truth_grf (T, 2) plate vGRF, NaN
where no plate measures the foot; truth_events (E, 3) [time s, side 0/1, 0 IC / 1 TO];
truth_lab_angles (T, 2, 4, 3) pelvis/hip/knee/ankle degrees and truth_lab_moments (T, 2, 3, 3)
hip/knee/ankle N·m/kg from the lab model when the file has them (NaN otherwise);
truth_belt_velocity (3,) m/s (zero over ground).
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import yaml
from scipy.signal import find_peaks

from services.analysis.clinical_angles import cardan_yxz
from services.analysis.events import SIDES, SideEvents, contact_from_events
from services.analysis.exports import progression_heading
from services.analysis.metrics import lowpass
from services.body import rotations as rot
from services.body.skeleton import (
    NUM_JOINTS,
    REST_OFFSETS,
    Skeleton,
    local_from_global,
)
from services.motion.bvh import euler_angles
from services.motion.upper_body import upper_body
from services.sensors.format import Session, SessionMeta, Subject, write_session
from services.sensors.synth import (
    GRAVITY,
    contact_runs,
    insole_cop,
    second_difference,
    split_grf,
)

MARKER_SET_DIR = Path(__file__).resolve().parent / "marker_sets"
FPS = 60.0
UNIT_M = {"mm": 0.001, "cm": 0.01, "m": 1.0, "meters": 1.0, "millimeters": 0.001}
MARKER_RADIUS_M = 0.007
KNEE_WIDTH_FRAC = 0.060  # default knee width / height when the file has none
ANKLE_WIDTH_FRAC = 0.040
SHOULDER_OFFSET_M = 0.05
MARKER_LOWPASS_HZ = 10.0
FORCE_LOWPASS_HZ = 25.0
CONTACT_N = 20.0
PLATE_FOOT_M = 0.10  # CoP within this distance of the heel–toe line: the foot is on the plate
PLATE_CLEAR_M = 0.15  # …and the other foot at least this far away
TREADMILL_SPEED = 0.3  # m/s of the stance foot
ZENI_MIN_STEP_S = 0.35
ZENI_PROMINENCE_M = 0.05
STILL_FOOT_SPEED = 0.25  # m/s: a foot this slow and this low is standing
STILL_FOOT_HEIGHT = 0.03
STILL_S = 0.15  # a still period lasts at least this long
FLAT_QUANTILE = 0.3
ARM_SWING_GAIN = 0.5
TRUNK_LEAN_RAD = math.radians(4.0)
MAX_GAP_S = 0.5
IC, TO = 0, 1

# ours (x forward, y left, z up) from a file whose vertical axis is `up`: v_ours = M · v_file.
UP_ROTATIONS = {
    "z": np.eye(3),
    "y": np.array([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]]),
    "x": np.array([[0.0, 1.0, 0.0], [0.0, 0.0, 1.0], [1.0, 0.0, 0.0]]),
}


class LabImportError(ValueError):
    """A lab file that cannot be turned into a session; the message says what is wrong."""


# ---------------------------------------------------------------- recordings


@dataclass
class Plate:
    """One force plate in our world: force on the subject (N, 3) N and CoP (N, 3) m at `rate`,
    sample 0 at the first marker frame; corners (4, 3) m when the file gives them."""

    force: np.ndarray
    cop: np.ndarray
    rate: float
    corners: np.ndarray | None = None
    name: str = ""


@dataclass
class LabRecording:
    """What a lab file holds, in our world (z up, m, N, s from the first marker frame)."""

    rate: float
    markers: dict[str, np.ndarray]
    plates: list[Plate] = field(default_factory=list)
    events: list[tuple[float, int, int]] = field(default_factory=list)  # (t, side, IC/TO)
    height_m: float | None = None
    mass_kg: float | None = None
    outputs: dict[str, np.ndarray] = field(default_factory=dict)  # lab model points (raw)
    parameters: dict[str, float] = field(default_factory=dict)  # C3D PROCESSING values
    moment_scale: float = 1.0  # lab moments × this = N·m/kg
    marker_set_hint: str = ""
    source: str = ""
    up: str = "z"
    t0: float = 0.0  # the first marker frame's time on the file's own clock, s

    @property
    def num_frames(self) -> int:
        return next(iter(self.markers.values())).shape[0] if self.markers else 0


# ---------------------------------------------------------------- marker sets


@dataclass(frozen=True)
class MarkerSet:
    """Marker labels by role; optional lab joint centres, parameters and model outputs."""

    name: str
    roles: dict[str, list[Any]]
    description: str = ""
    match: tuple[str, ...] = ()
    joint_centres: dict[str, list[Any]] = field(default_factory=dict)
    centre_of_mass: tuple[str, ...] = ()
    parameters: dict[str, str] = field(default_factory=dict)
    angles: dict[str, str] = field(default_factory=dict)
    moments: dict[str, str] = field(default_factory=dict)

    def resolve(self, markers: dict[str, np.ndarray], role: str,
                table: dict[str, list[Any]] | None = None) -> np.ndarray | None:
        """The role's trajectory (T, 3): its first candidate present in the file (a nested
        list: the mean of all its labels); None when none is."""
        for cand in (table if table is not None else self.roles).get(role, []):
            names = cand if isinstance(cand, list) else [cand]
            if all(n in markers and np.isfinite(markers[n]).any() for n in names):
                return np.mean([markers[n] for n in names], axis=0)
        return None


def load_marker_set(name_or_path: str | Path) -> MarkerSet:
    """A marker set by file path or by the name of a YAML file in marker_sets/."""
    p = Path(name_or_path)
    if not p.suffix:
        p = MARKER_SET_DIR / f"{name_or_path}.yaml"
    if not p.is_file():
        known = ", ".join(sorted(q.stem for q in MARKER_SET_DIR.glob("*.yaml")))
        raise LabImportError(f"marker set {name_or_path!r} not found (known: {known})")
    try:
        d = yaml.safe_load(p.read_text())
    except yaml.YAMLError as e:
        raise LabImportError(f"marker set {p}: not valid YAML ({e})") from None
    if not isinstance(d, dict) or not isinstance(d.get("roles"), dict):
        raise LabImportError(f"marker set {p}: needs a 'roles' mapping of role → labels")
    return MarkerSet(
        name=str(d.get("name", p.stem)),
        roles={k: list(v) for k, v in d["roles"].items()},
        description=str(d.get("description", "")),
        match=tuple(str(m).lower() for m in d.get("match", [])),
        joint_centres={k: list(v) for k, v in (d.get("joint_centres") or {}).items()},
        centre_of_mass=tuple(d.get("centre_of_mass") or ()),
        parameters=dict(d.get("parameters") or {}),
        angles=dict(d.get("angles") or {}),
        moments=dict(d.get("moments") or {}),
    )


def marker_sets() -> list[MarkerSet]:
    """Every marker set shipped in marker_sets/."""
    return [load_marker_set(p) for p in sorted(MARKER_SET_DIR.glob("*.yaml"))]


PELVIS_ROLES = ("left_asis", "right_asis", "sacrum")
LEG_ROLES = tuple(f"{s}_{r}" for s in SIDES for r in ("knee", "ankle", "heel", "toe"))


def choose_marker_set(rec: LabRecording, name: str | Path | None = None) -> MarkerSet:
    """The named marker set, or the shipped one that resolves the most roles (the file's
    declared marker set name breaks ties)."""
    if name is not None:
        return load_marker_set(name)
    hint = re.sub(r"[\s\-_]", "", rec.marker_set_hint.lower())
    best, score = None, (-1, -1)
    for ms in marker_sets():
        found = sum(ms.resolve(rec.markers, r) is not None for r in ms.roles)
        named = int(any(re.sub(r"[\s\-_]", "", m) in hint for m in ms.match if hint))
        if (found, named) > score:
            best, score = ms, (found, named)
    if best is None or score[0] == 0:
        raise LabImportError("no marker set matches the file's marker labels; write a YAML "
                             f"in {MARKER_SET_DIR} and pass it with --marker-set")
    return best


# ---------------------------------------------------------------- axes and units


def up_rotation(up: str) -> np.ndarray:
    """Rotation (3, 3) taking a file's coordinates with vertical axis `up` ('x', 'y', 'z', or
    '-x', …) to ours (z up), by an axis permutation (and a half turn for '-')."""
    u = up.strip().lower()
    neg = u.startswith("-")
    u = u.lstrip("+-")
    if u not in UP_ROTATIONS:
        raise LabImportError(f"up axis {up!r} must be x, y or z (optionally signed)")
    m = UP_ROTATIONS[u]
    return np.diag([1.0, -1.0, -1.0]) @ m if neg else m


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


def _to_world(x: np.ndarray, m: np.ndarray) -> np.ndarray:
    return np.asarray(x, dtype=np.float64) @ m.T


# ---------------------------------------------------------------- readers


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


# ---------------------------------------------------------------- geometry helpers


def unit(v: np.ndarray) -> np.ndarray:
    return v / np.maximum(np.linalg.norm(v, axis=-1, keepdims=True), 1e-12)


def _frame(primary: np.ndarray, hint: np.ndarray, p: int, h: int) -> np.ndarray:
    """Rotation matrices (…, 3, 3) whose column p is along `primary` and column h in the plane
    of primary and `hint` (right-handed)."""
    a = unit(primary)
    b = unit(hint - (hint * a).sum(-1, keepdims=True) * a)
    k = 3 - p - h
    c = np.cross(a, b) if (h - p) % 3 == 1 else np.cross(b, a)
    cols = [None, None, None]
    cols[p], cols[h], cols[k] = a, b, c
    return np.stack(cols, axis=-1)


def _segment_quat(measured: np.ndarray, rest: np.ndarray) -> np.ndarray:
    """Global SMPL body rotations (T, 4) from the measured frames (T, 3, 3) and the same
    construction on the rest pose (3, 3)."""
    return rot.matrix_to_quat(measured @ rest.T)


def _rest(p: int, primary: np.ndarray, h: int, hint: np.ndarray) -> np.ndarray:
    return _frame(np.asarray(primary, float), np.asarray(hint, float), p, h)


EY, EZ, EX = np.array([0.0, 1.0, 0.0]), np.array([0.0, 0.0, 1.0]), np.array([1.0, 0.0, 0.0])


def _horizontal(v: np.ndarray) -> np.ndarray:
    return np.array([v[0], v[1], 0.0])


# SMPL joints: 1/2 hips (thigh bodies), 4/5 knees (shanks), 7/8 ankles (feet), 10/11 toes,
# 16/17 shoulders (upper arms), 18/19 elbows (forearms), 20/21 wrists.
HIP, KNEE, ANKLE, TOE = (1, 2), (4, 5), (7, 8), (10, 11)
SHOULDER, ELBOW, WRIST = (16, 17), (18, 19), (20, 21)
REST = {
    "thigh": [_rest(2, -REST_OFFSETS[KNEE[s]], 1, EY) for s in range(2)],
    "shank": [_rest(2, -REST_OFFSETS[ANKLE[s]], 1, EY) for s in range(2)],
    # the foot's secondary axis is the shank's medio-lateral one (Plug-in Gait style)
    "foot": [_rest(0, _horizontal(REST_OFFSETS[TOE[s]]), 1,
                   _rest(2, -REST_OFFSETS[ANKLE[s]], 1, EY)[:, 1]) for s in range(2)],
    "upper_arm": [_rest(1, REST_OFFSETS[ELBOW[s]], 0, EX) for s in range(2)],
    "forearm": [_rest(1, REST_OFFSETS[WRIST[s]], 0, EX) for s in range(2)],
}


# ---------------------------------------------------------------- gap filling, filtering


def _fill(x: np.ndarray, rate: float, name: str) -> np.ndarray:
    """Gaps (NaN) filled by linear interpolation; ends held. Raises on gaps over MAX_GAP_S."""
    x = np.array(x, dtype=np.float64)
    ok = np.isfinite(x).all(axis=1)
    if ok.all():
        return x
    if ok.sum() < 2:
        raise LabImportError(f"marker {name} is missing in almost every frame")
    bad = contact_runs(~ok)
    inner = [(a, b) for a, b in bad if a > 0 and b < len(ok) - 1]
    if any((b - a + 1) / rate > MAX_GAP_S for a, b in inner):
        raise LabImportError(f"marker {name} has a gap longer than {MAX_GAP_S} s")
    idx = np.arange(len(x))
    return np.stack([np.interp(idx, idx[ok], x[ok, k]) for k in range(3)], -1)


def _valid_span(markers: dict[str, np.ndarray], ms: MarkerSet, roles: tuple[str, ...]) -> slice:
    """The frames where every required role's markers are present (leading / trailing gaps
    cut off)."""
    ok = None
    for r in roles:
        v = ms.resolve(markers, r)
        if v is None:
            continue
        good = np.isfinite(v).all(axis=1)
        ok = good if ok is None else ok & good
    if ok is None or not ok.any():
        raise LabImportError("the required markers are never all visible")
    idx = np.flatnonzero(ok)
    return slice(int(idx[0]), int(idx[-1]) + 1)


# ---------------------------------------------------------------- building blocks


@dataclass
class _Body:
    """Per-frame marker geometry at the lab's rate (m, our world)."""

    rate: float
    m: dict[str, np.ndarray]  # role → (T, 3)
    hjc: list[np.ndarray] = field(default_factory=list)
    kjc: list[np.ndarray] = field(default_factory=list)
    ajc: list[np.ndarray] = field(default_factory=list)
    knee_axis: list[np.ndarray] = field(default_factory=list)  # pointing to the subject's left
    pelvis: np.ndarray | None = None  # (T, 3, 3)
    arms: bool = False
    trunk: bool = False
    head: bool = False

    def has(self, *roles: str) -> bool:
        return all(r in self.m for r in roles)


def _roles(rec: LabRecording, ms: MarkerSet, span: slice) -> dict[str, np.ndarray]:
    out = {}
    for role in ms.roles:
        v = ms.resolve(rec.markers, role)
        if v is not None:
            v = _fill(v[span], rec.rate, role)
            out[role] = lowpass(v, rec.rate, MARKER_LOWPASS_HZ)
    for role in ms.joint_centres:
        v = ms.resolve(rec.markers, role, ms.joint_centres)
        if v is not None and np.isfinite(v[span]).all(axis=1).mean() > 0.9:
            out[f"jc_{role}"] = lowpass(_fill(v[span], rec.rate, role), rec.rate,
                                        MARKER_LOWPASS_HZ)
    for cand in ms.centre_of_mass:
        com = rec.markers.get(cand)
        if com is not None and np.isfinite(com[span]).all(axis=1).mean() > 0.9:
            out["centre_of_mass"] = lowpass(_fill(com[span], rec.rate, cand), rec.rate,
                                            MARKER_LOWPASS_HZ)
            break
    return out


def _param(rec: LabRecording, ms: MarkerSet, key: str, default: float) -> float:
    label = ms.parameters.get(key)
    v = rec.parameters.get(label) if label else None
    return v / 1000.0 if v is not None and v > 0 else default


def _chord(proximal: np.ndarray, wand: np.ndarray, lateral: np.ndarray, offset: float,
           left: np.ndarray, side: int) -> tuple[np.ndarray, np.ndarray]:
    """Plug-in Gait's chord construction: the joint centre `offset` medial of the lateral
    marker, in the plane of (proximal centre, wand, lateral marker), with the line to the
    proximal centre perpendicular to the offset. `left` (T, 3) is the pelvis's left axis,
    which fixes which way is lateral. Returns the centre and its left-pointing axis."""
    normal = unit(np.cross(wand - proximal, lateral - proximal))
    out = 1.0 if side == 0 else -1.0  # lateral is +left for the left leg
    jc = lateral - offset * out * left
    axis = left
    for _ in range(4):
        axis = unit(np.cross(normal, unit(proximal - jc)))
        axis = axis * np.sign((axis * left).sum(-1, keepdims=True) + 1e-12)
        jc = lateral - offset * out * axis
    return jc, axis


def _legs(rec: LabRecording, ms: MarkerSet, b: _Body, height: float) -> None:
    m = b.m
    asis_l, asis_r, sac = m["left_asis"], m["right_asis"], m["sacrum"]
    mid = 0.5 * (asis_l + asis_r)
    b.pelvis = _frame(asis_l - asis_r, mid - sac, 1, 0)
    pw = np.linalg.norm(asis_l - asis_r, axis=-1, keepdims=True)
    pd = np.linalg.norm(mid - sac, axis=-1, keepdims=True)
    for s, side in enumerate(SIDES):
        sign = 1.0 if s == 0 else -1.0
        if f"jc_{side}_hip" in m:
            hjc = m[f"jc_{side}_hip"]
        else:  # Harrington et al. (2007), pelvis frame, metres
            local = np.concatenate([-0.24 * pd - 0.0099, sign * (0.33 * pw + 0.0073),
                                    -0.30 * pw - 0.0109], axis=-1)
            hjc = mid + np.einsum("tij,tj->ti", b.pelvis, local)
        b.hjc.append(hjc)
        knee, ankle = m[f"{side}_knee"], m[f"{side}_ankle"]
        medial = m.get(f"{side}_knee_medial")
        if f"jc_{side}_knee" in m:  # the lab model's centre; its flexion axis runs laterally
            kjc = m[f"jc_{side}_knee"]
            kax = unit(knee - (kjc if medial is None else medial)) * sign
        elif medial is not None:
            kjc = 0.5 * (knee + medial)
            kax = unit(knee - medial) * sign
        else:
            width = _param(rec, ms, f"{side}_knee_width", KNEE_WIDTH_FRAC * height)
            wand = m.get(f"{side}_thigh", hjc + 0.1 * b.pelvis[..., 0])
            kjc, kax = _chord(hjc, wand, knee, 0.5 * width + MARKER_RADIUS_M,
                              b.pelvis[..., 1], s)
        b.kjc.append(kjc)
        b.knee_axis.append(kax)
        if f"jc_{side}_ankle" in m:
            ajc = m[f"jc_{side}_ankle"]
        elif f"{side}_ankle_medial" in m:
            ajc = 0.5 * (ankle + m[f"{side}_ankle_medial"])
        else:
            width = _param(rec, ms, f"{side}_ankle_width", ANKLE_WIDTH_FRAC * height)
            wand = m.get(f"{side}_tibia", kjc + 0.1 * b.pelvis[..., 0])
            ajc, _ = _chord(kjc, wand, ankle, 0.5 * width + MARKER_RADIUS_M,
                            b.pelvis[..., 1], s)
        b.ajc.append(ajc)


def _ankle_axis(b: _Body, s: int) -> np.ndarray:
    side = SIDES[s]
    sign = 1.0 if s == 0 else -1.0
    if b.has(f"{side}_ankle_medial"):
        return unit(b.m[f"{side}_ankle"] - b.m[f"{side}_ankle_medial"]) * sign
    return unit(b.m[f"{side}_ankle"] - b.ajc[s]) * sign


def _global_rotations(b: _Body) -> dict[int, np.ndarray]:
    """Global SMPL rotations (T, 4) of the bodies the markers give."""
    g: dict[int, np.ndarray] = {0: rot.matrix_to_quat(b.pelvis)}
    for s, side in enumerate(SIDES):
        g[HIP[s]] = _segment_quat(_frame(b.hjc[s] - b.kjc[s], b.knee_axis[s], 2, 1),
                                  REST["thigh"][s])
        g[KNEE[s]] = _segment_quat(_frame(b.kjc[s] - b.ajc[s], b.knee_axis[s], 2, 1),
                                   REST["shank"][s])
        foot = b.m[f"{side}_toe"] - b.m[f"{side}_heel"]
        g[ANKLE[s]] = _segment_quat(_frame(foot, _ankle_axis(b, s), 0, 1), REST["foot"][s])
    if b.trunk:
        up = (0.5 * (b.m["c7"] + b.m["clavicle"]) - 0.5 * (b.m["t10"] + b.m["sternum"]))
        fwd = 0.5 * (b.m["clavicle"] + b.m["sternum"]) - 0.5 * (b.m["c7"] + b.m["t10"])
        g[9] = rot.matrix_to_quat(_frame(up, fwd, 2, 0))
    if b.head:
        g[15] = rot.matrix_to_quat(_frame(b.m["head_front"] - b.m["head_back"],
                                          b.m["head_left"] - b.m["head_right"], 0, 1))
    if b.arms:
        for s, side in enumerate(SIDES):
            radial = b.m[f"{side}_wrist_radial"] - b.m[f"{side}_wrist_ulnar"]
            sjc, ejc, wjc = _arm_centres(b, s)
            g[SHOULDER[s]] = _segment_quat(_frame(ejc - sjc, radial, 1, 0),
                                           REST["upper_arm"][s])
            g[ELBOW[s]] = _segment_quat(_frame(wjc - ejc, radial, 1, 0), REST["forearm"][s])
    return g


def _arm_centres(b: _Body, s: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Shoulder (below the shoulder marker along the thorax's up axis), elbow (the elbow
    marker) and wrist (midpoint of the wrist bar) centres."""
    side = SIDES[s]
    up = unit(0.5 * (b.m["c7"] + b.m["clavicle"]) - 0.5 * (b.m["t10"] + b.m["sternum"])) \
        if b.trunk else np.broadcast_to(EZ, b.m[f"{side}_shoulder"].shape)
    sjc = b.m[f"{side}_shoulder"] - (SHOULDER_OFFSET_M + MARKER_RADIUS_M) * up
    wjc = 0.5 * (b.m[f"{side}_wrist_radial"] + b.m[f"{side}_wrist_ulnar"])
    return sjc, b.m[f"{side}_elbow"], wjc


def flat_foot(q: np.ndarray, contact: np.ndarray) -> np.ndarray:
    """Foot rotations (T, 4) with a constant correction so that the foot is flat (its tilt,
    heading removed, is zero) in foot-flat: the FLAT_QUANTILE least rotating frames of each
    stance in `contact` (T,). The markers' heel–toe / malleolar axes are not quite the sole's,
    as Plug-in Gait's static 'foot flat' offsets allow for."""
    tilt = rot.quat_mul(rot.quat_conj(rot.heading_quat(q)), q)
    spin = np.linalg.norm(rot.angular_velocity(q, 1.0), axis=-1)
    mids: list[int] = []
    for a, e in contact_runs(contact):
        if e - a < 8:
            continue
        run = np.arange(a, e + 1)
        mids += run[spin[run] <= np.quantile(spin[run], FLAT_QUANTILE)].tolist()
    if len(mids) < 5:
        return q
    t = tilt[mids]
    t = np.where((t @ t[0])[:, None] < 0, -t, t)
    c = rot.quat_normalize(t.mean(axis=0))
    return rot.quat_normalize(rot.quat_mul(q, rot.quat_conj(c)))


def calibrate_to(measured: np.ndarray, reference: np.ndarray) -> np.ndarray:
    """measured (T, 4) times the constant segment-frame rotation c that puts its mean on the
    reference's: c = mean(measured⁻¹ · reference). A real watch is calibrated in a standing
    pose onto the model's; a lab file has no standing trial, so the whole recording's mean
    pose relative to the model arm (hung on the same measured pelvis) stands in for it."""
    d = rot.quat_mul(rot.quat_conj(measured), reference)
    d = np.where((d @ d[0])[:, None] < 0, -d, d)
    return rot.quat_normalize(rot.quat_mul(measured, rot.quat_normalize(d.mean(axis=0))))


def _split(q: np.ndarray, n: int) -> np.ndarray:
    """A rotation's n-th root (same axis, angle / n)."""
    return rot.axis_angle_to_quat(rot.quat_to_axis_angle(q) / n)


def _assemble(b: _Body, g: dict[int, np.ndarray], skel: Skeleton,
              heading: np.ndarray) -> np.ndarray:
    """Local SMPL rotations (T, 24, 4): the measured bodies, the upper-body model elsewhere.
    Measured arms are calibrated onto the model's (`calibrate_to`); their rotations in `g`
    are replaced by the calibrated ones."""
    T = g[0].shape[0]
    glob = np.tile(rot.identity_quat((NUM_JOINTS,)), (T, 1, 1))
    for j in (0, *HIP, *KNEE, *ANKLE):
        glob[:, j] = g[j]
    glob[:, TOE[0]], glob[:, TOE[1]] = g[ANKLE[0]], g[ANKLE[1]]
    local = local_from_global(glob)
    rel = rot.quat_mul(rot.quat_conj(rot.quat_about_z(heading)), g[0])
    zxy = euler_angles(rel, "ZXY")  # pelvis = Rz(heading + rot) · Rx(roll) · Ry(tilt)
    hip_flex = [-cardan_yxz(local[:, HIP[s]])[:, 0] for s in range(2)]
    ch = {"rot": zxy[:, 0], "roll": zxy[:, 1], "tilt": zxy[:, 2],
          "lean": np.full(T, TRUNK_LEAN_RAD), "side_lean": np.zeros(T),
          "arm_l": ARM_SWING_GAIN * (hip_flex[1] - hip_flex[1].mean()),
          "arm_r": ARM_SWING_GAIN * (hip_flex[0] - hip_flex[0].mean())}
    upper_body(local, g[0], heading, ch)
    if 9 in g:  # measured thorax: the pelvis→thorax rotation shared by the three spine joints
        third = _split(rot.quat_mul(rot.quat_conj(g[0]), g[9]), 3)
        for j in (3, 6, 9):
            local[:, j] = third
    thorax = rot.quat_mul(rot.quat_mul(rot.quat_mul(g[0], local[:, 3]), local[:, 6]),
                          local[:, 9])
    if 15 in g:
        half = _split(rot.quat_mul(rot.quat_conj(thorax), g[15]), 2)
        local[:, 12] = local[:, 15] = half
    if SHOULDER[0] in g:
        for s in range(2):
            collar = rot.quat_mul(thorax, local[:, 13 + s])
            model_ua = rot.quat_mul(collar, local[:, SHOULDER[s]])
            model_fa = rot.quat_mul(model_ua, local[:, ELBOW[s]])
            upper = calibrate_to(g[SHOULDER[s]], model_ua)
            fore = calibrate_to(g[ELBOW[s]], model_fa)
            g[SHOULDER[s]], g[ELBOW[s]] = upper, fore
            local[:, SHOULDER[s]] = rot.quat_mul(rot.quat_conj(collar), upper)
            local[:, ELBOW[s]] = rot.quat_mul(rot.quat_conj(upper), fore)
            local[:, WRIST[s]] = rot.identity_quat((T,))
    return rot.quat_normalize(local)


# ---------------------------------------------------------------- contact and plates


def zeni_events(b: _Body) -> dict[str, SideEvents]:
    """Initial contact / toe off by Zeni et al. (2008): maxima of the heel's and minima of the
    toe's position ahead of the sacrum along the pelvis's forward axis."""
    fwd = unit(np.concatenate([b.pelvis[..., :2, 0], np.zeros((b.pelvis.shape[0], 1))], -1))
    sac = b.m["sacrum"]
    out = {}
    dist = max(1, int(ZENI_MIN_STEP_S * b.rate * 2))
    for side in SIDES:
        heel = ((b.m[f"{side}_heel"] - sac) * fwd).sum(-1)
        toe = ((b.m[f"{side}_toe"] - sac) * fwd).sum(-1)
        ic, _ = find_peaks(heel, distance=dist, prominence=ZENI_PROMINENCE_M)
        to, _ = find_peaks(-toe, distance=dist, prominence=ZENI_PROMINENCE_M)
        out[side] = SideEvents(ic / b.rate, to / b.rate)
    return out


def still_feet(b: _Body) -> np.ndarray:
    """Feet (T, 2) standing still: heel and toe markers both slower than STILL_FOOT_SPEED and
    the lower within STILL_FOOT_HEIGHT of that foot's floor level, for at least STILL_S."""
    out = np.zeros((b.m["left_heel"].shape[0], 2), bool)
    for s, side in enumerate(SIDES):
        heel, toe = b.m[f"{side}_heel"], b.m[f"{side}_toe"]
        speed = np.maximum(*(np.linalg.norm(np.gradient(x, 1.0 / b.rate, axis=0), axis=-1)
                             for x in (heel, toe)))
        low = np.minimum(heel[:, 2], toe[:, 2])
        ok = (speed < STILL_FOOT_SPEED) & (low < np.percentile(low, 2) + STILL_FOOT_HEIGHT)
        for a, e in contact_runs(ok):
            if (e - a + 1) / b.rate >= STILL_S:
                out[a:e + 1, s] = True
    return out


def _segment_distance(p: np.ndarray, a: np.ndarray, c: np.ndarray) -> np.ndarray:
    """Horizontal distance (T,) from points p to the segments a–c."""
    p, a, c = p[..., :2], a[..., :2], c[..., :2]
    d = c - a
    t = np.clip(((p - a) * d).sum(-1) / np.maximum((d * d).sum(-1), 1e-12), 0.0, 1.0)
    return np.linalg.norm(p - (a + t[..., None] * d), axis=-1)


def _plates_at(rec: LabRecording, times: np.ndarray) -> list[tuple[np.ndarray, np.ndarray]]:
    """Each plate's force (T, 3) and CoP (T, 3) low-passed and sampled at `times` (s from the
    first marker frame); CoP NaN where the plate is unloaded."""
    out = []
    for pl in rec.plates:
        f = np.nan_to_num(pl.force)
        cop = np.nan_to_num(pl.cop)
        loaded = f[:, 2] > CONTACT_N / 4
        moment = cop[:, :2] * np.where(loaded, f[:, 2], 0.0)[:, None]
        if pl.rate > 2 * FORCE_LOWPASS_HZ * 1.2:
            f = lowpass(f, pl.rate, FORCE_LOWPASS_HZ)
            moment = lowpass(moment, pl.rate, FORCE_LOWPASS_HZ)
        tp = np.arange(f.shape[0]) / pl.rate
        fi = np.stack([np.interp(times, tp, f[:, k], left=0.0, right=0.0) for k in range(3)], -1)
        mi = np.stack([np.interp(times, tp, moment[:, k], left=0.0, right=0.0)
                       for k in range(2)], -1)
        on = fi[:, 2] > CONTACT_N / 4
        ci = np.full((len(times), 3), np.nan)
        ci[on, :2] = mi[on] / fi[on, 2:3]
        ci[on, 2] = np.interp(times, tp, cop[:, 2])[on]
        out.append((fi, ci))
    return out


def _feet_on_plates(b: _Body, plates: list[tuple[np.ndarray, np.ndarray]],
                    down: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Per foot (T, 2): measured vertical force, CoP (T, 2, 3), whether a plate measures it
    (its CoP under that foot and the other foot, if on the ground (`down`, T×2), clear of it;
    a foot near a loaded plate it is not alone on is not measured), and the index of the plate
    carrying it (−1: none)."""
    T = b.m["left_heel"].shape[0]
    fz = np.zeros((T, 2))
    moment = np.zeros((T, 2, 2))
    measured = np.zeros((T, 2), bool)
    spoiled = np.zeros((T, 2), bool)
    owner = np.full((T, 2), -1)
    best = np.zeros((T, 2))
    for i, (f, cop) in enumerate(plates):
        loaded = f[:, 2] > CONTACT_N
        d = np.stack([_segment_distance(np.nan_to_num(cop), b.m[f"{s}_heel"], b.m[f"{s}_toe"])
                      for s in SIDES], -1)
        for s in range(2):
            clear = (d[:, 1 - s] > PLATE_CLEAR_M) | ~down[:, 1 - s]
            mine = loaded & (d[:, s] < PLATE_FOOT_M) & clear
            fz[mine, s] += f[mine, 2]
            moment[mine, s] += f[mine, 2:3] * cop[mine, :2]
            measured[mine, s] = True
            spoiled[loaded & ~mine & (d[:, s] < PLATE_CLEAR_M), s] = True
            top = mine & (f[:, 2] > best[:, s])
            owner[top, s] = i
            best[top, s] = f[top, 2]
    measured &= ~spoiled
    owner[~measured] = -1
    cop_out = np.full((T, 2, 3), np.nan)
    ok = measured & (fz > 0)
    cop_out[..., :2][ok] = moment[ok] / fz[ok][:, None]
    cop_out[..., 2][ok] = 0.0
    return np.where(measured, fz, 0.0), cop_out, measured, owner


def _merge_contact(marker: np.ndarray, loaded: np.ndarray, owner: np.ndarray,
                   plates: list[tuple[np.ndarray, np.ndarray]], rate: float) -> np.ndarray:
    """Marker-based contact, with each stance's edges taken from the plate that measures it
    where that plate is unloaded just outside the edge (a clean landing / lift-off on it)."""
    c = marker.astype(bool).copy()
    T = c.shape[0]
    pad = int(0.15 * rate)
    for s in range(2):
        for la, le in contact_runs(loaded[:, s]):
            lo, hi = max(0, la - pad), min(T, le + pad + 1)
            runs = [(a, e) for a, e in contact_runs(c[:, s]) if e >= lo and a < hi]
            a = min([la, *[r[0] for r in runs]])
            e = max([le, *[r[1] for r in runs]])
            fa, fe = plates[owner[la, s]][0][:, 2], plates[owner[le, s]][0][:, 2]
            start = la if la == 0 or fa[la - 1] < CONTACT_N else a
            end = le if le == T - 1 or fe[le + 1] < CONTACT_N else e
            c[a:e + 1, s] = False
            c[start:end + 1, s] = True
    return c


def _belt_velocity(b: _Body, contact: np.ndarray) -> np.ndarray:
    """The treadmill belt's velocity (3,) m/s: the median velocity of the stance feet (zero
    when it is slower than TREADMILL_SPEED, i.e. over ground)."""
    vels = []
    for s in range(2):
        v = np.gradient(b.ajc[s], 1.0 / b.rate, axis=0)
        inner = contact[:, s].copy()
        for a, e in contact_runs(contact[:, s]):  # middle half of each stance
            q = (e - a) // 4
            inner[a:e + 1] = False
            inner[a + q:e - q + 1] = True
        if inner.any():
            vels.append(v[inner])
    if not vels:
        return np.zeros(3)
    med = np.median(np.concatenate(vels), axis=0)
    med[2] = 0.0
    return med if np.hypot(med[0], med[1]) > TREADMILL_SPEED else np.zeros(3)


# ---------------------------------------------------------------- the session


@dataclass
class _Frames:
    """What is sampled on the 60 Hz grid."""

    times: np.ndarray
    src: np.ndarray  # fractional source frame of each 60 Hz sample

    def linear(self, x: np.ndarray) -> np.ndarray:
        i0 = np.clip(np.floor(self.src).astype(int), 0, x.shape[0] - 2)
        w = (self.src - i0).reshape(-1, *([1] * (x.ndim - 1)))
        return x[i0] * (1 - w) + x[i0 + 1] * w

    def slerp(self, q: np.ndarray) -> np.ndarray:
        i0 = np.clip(np.floor(self.src).astype(int), 0, q.shape[0] - 2)
        w = self.src - i0
        return rot.quat_slerp(q[i0], q[i0 + 1], w.reshape(-1, *([1] * (q.ndim - 2))))

    def nearest(self, x: np.ndarray) -> np.ndarray:
        return x[np.clip(np.round(self.src).astype(int), 0, x.shape[0] - 1)]


def _lab_outputs(rec: LabRecording, ms: MarkerSet, span: slice, fr: _Frames
                 ) -> tuple[np.ndarray, np.ndarray]:
    T = len(fr.times)
    angles = np.full((T, 2, 4, 3), np.nan)
    moments = np.full((T, 2, 3, 3), np.nan)
    for s, side in enumerate(SIDES):
        for j, joint in enumerate(("pelvis", "hip", "knee", "ankle")):
            label = ms.angles.get(f"{side}_{joint}")
            if label in rec.outputs:
                angles[:, s, j] = fr.linear(rec.outputs[label][span])
        for j, joint in enumerate(("hip", "knee", "ankle")):
            label = ms.moments.get(f"{side}_{joint}")
            if label in rec.outputs:
                moments[:, s, j] = fr.linear(rec.outputs[label][span]) * rec.moment_scale
    return angles, moments


def lab_session(rec: LabRecording, marker_set: str | Path | None = None,
                height_m: float | None = None, mass_kg: float | None = None) -> Session:
    """A session v1 (60 Hz) with virtual wearables and truth arrays from a lab recording."""
    ms = choose_marker_set(rec, marker_set)
    height = height_m or rec.height_m
    mass = mass_kg or rec.mass_kg
    if not height or not mass:
        what = " and ".join(n for n, v in (("height", height), ("mass", mass)) if not v)
        raise LabImportError(f"{rec.source}: the file has no subject {what}; pass "
                             "--height (m) and --mass (kg)")
    required = (*PELVIS_ROLES, *LEG_ROLES)
    missing = [r for r in required if ms.resolve(rec.markers, r) is None]
    if missing:
        raise LabImportError(f"{rec.source}: marker set {ms.name!r} cannot resolve "
                             + ", ".join(missing) + " from the file's markers")
    span = _valid_span(rec.markers, ms, required)
    b = _Body(rate=rec.rate, m=_roles(rec, ms, span))
    b.trunk = b.has("c7", "t10", "clavicle", "sternum")
    b.head = b.has("head_front", "head_back", "head_left", "head_right")
    b.arms = all(b.has(f"{s}_shoulder", f"{s}_elbow", f"{s}_wrist_radial",
                       f"{s}_wrist_ulnar") for s in SIDES)
    _legs(rec, ms, b, height)
    Tm = b.m["left_heel"].shape[0]
    if Tm / rec.rate < 1.0:
        raise LabImportError(f"{rec.source}: only {Tm / rec.rate:.2f} s of usable markers; "
                             "a session needs at least 1 s")
    t_src = (np.arange(Tm) + span.start) / rec.rate
    plates = _plates_at(rec, t_src)
    marker_contact = (contact_from_events(zeni_events(b), np.arange(Tm) / rec.rate) > 0.5) \
        | still_feet(b)
    fz, cop_w, measured, owner = _feet_on_plates(b, plates, marker_contact)
    loaded = measured & (fz > CONTACT_N)
    contact = _merge_contact(marker_contact, loaded, owner, plates, rec.rate)
    belt = _belt_velocity(b, contact)
    shift = np.outer(np.arange(Tm) / rec.rate, belt)
    b.m = {k: v - shift for k, v in b.m.items()}
    b.hjc = [x - shift for x in b.hjc]
    b.kjc = [x - shift for x in b.kjc]
    b.ajc = [x - shift for x in b.ajc]
    cop_w = cop_w - shift[:, None]
    skel = Skeleton(height)
    g = _global_rotations(b)
    for s in range(2):
        g[ANKLE[s]] = flat_foot(g[ANKLE[s]], contact[:, s])
    hip_mid = 0.5 * (b.hjc[0] + b.hjc[1])
    root = hip_mid + rot.quat_apply(g[0], np.broadcast_to(
        -0.5 * (skel.offsets[1] + skel.offsets[2]), hip_mid.shape))
    heading = np.unwrap(progression_heading(root, g[0], rec.rate))
    local = _assemble(b, g, skel, heading)

    n = int(math.floor((Tm - 1) / rec.rate * FPS + 1e-6)) + 1
    fr = _Frames(times=np.arange(n) / FPS, src=np.arange(n) / FPS * rec.rate)
    root60 = fr.linear(root)
    local60 = rot.quat_normalize(fr.slerp(local))
    pos_fk, glob60 = skel.fk(local60, root60)
    # IMUs: measured foot frames and ankle centres; forearms and wrist centres (or the model's)
    feet_q = [fr.slerp(g[ANKLE[s]]) for s in range(2)]
    ankles = [fr.linear(b.ajc[s]) for s in range(2)]
    if b.arms:
        wrists = [fr.linear(_arm_centres(b, s)[2]) for s in range(2)]
        fore_q = [fr.slerp(g[ELBOW[s]]) for s in range(2)]
    else:
        wrists = [pos_fk[:, WRIST[s]] for s in range(2)]
        fore_q = [glob60[:, ELBOW[s]] for s in range(2)]
    imu_ori = rot.quat_normalize(np.stack([fore_q[0], fore_q[1], feet_q[0], feet_q[1]], 1))
    imu_acc = second_difference(np.stack([wrists[0], wrists[1], ankles[0], ankles[1]], 1), FPS)
    contact60 = fr.nearest(contact)
    measured60 = fr.nearest(measured)
    fz60 = fr.linear(fz)
    com = fr.linear(b.m["centre_of_mass"]) if "centre_of_mass" in b.m else root60
    grf, cop = _insoles(skel, mass, contact60, measured60, fz60,
                        np.stack([fr.nearest(cop_w[:, s]) for s in range(2)], 1), com,
                        feet_q, ankles)
    events, truth_contact, event_source = _truth_events(rec, span, fr, contact60)
    joint_pos = np.full((n, NUM_JOINTS, 3), np.nan)
    joint_pos[:, 0] = root60
    for s in range(2):
        joint_pos[:, HIP[s]] = fr.linear(b.hjc[s])
        joint_pos[:, KNEE[s]] = fr.linear(b.kjc[s])
        joint_pos[:, ANKLE[s]] = ankles[s]
        if b.arms:
            sjc, ejc, wjc = _arm_centres(b, s)
            joint_pos[:, SHOULDER[s]] = fr.linear(sjc)
            joint_pos[:, ELBOW[s]] = fr.linear(ejc)
            joint_pos[:, WRIST[s]] = fr.linear(wjc)
    lab_angles, lab_moments = _lab_outputs(rec, ms, span, fr)
    truth = {
        "truth_root_pos": root60,
        "truth_joint_pos": joint_pos,
        "truth_joint_quat": local60,
        "truth_contact": truth_contact,
        "truth_grf": np.where(measured60, fz60, np.nan),
        "truth_events": np.array(events, dtype=float).reshape(-1, 3),
        "truth_lab_angles": lab_angles,
        "truth_lab_moments": lab_moments,
        "truth_belt_velocity": belt,
    }
    coverage = [round(100.0 * float(measured60[contact60[:, s], s].mean()), 1)
                if contact60[:, s].any() else 0.0 for s in range(2)]
    devices = _devices(ms, b, coverage)
    ground = (f"treadmill, belt {np.hypot(*belt[:2]):.2f} m/s removed" if belt.any()
              else "overground")
    notes = (f"imported from {Path(rec.source.split(' + ')[0]).name} ({ms.name}); {ground}; "
             f"wrists {'from arm markers' if b.arms else 'SYNTHETIC (no arm markers)'}; "
             f"events from {event_source}")
    meta = SessionMeta(subject=Subject(height_m=float(height), mass_kg=float(mass)),
                       sample_rate_hz=FPS, devices=devices, notes=notes)
    return Session(time=fr.times, imu_ori=imu_ori, imu_acc=imu_acc, insole_grf=grf,
                   insole_cop=cop, insole_contact=contact60.astype(float), meta=meta,
                   truth=truth)


def _insoles(skel: Skeleton, mass: float, contact: np.ndarray, measured: np.ndarray,
             fz: np.ndarray, cop_w: np.ndarray, com: np.ndarray, feet_q: list[np.ndarray],
             ankles: list[np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
    """vGRF (T, 2) and insole-frame CoP (T, 2, 2) at 60 Hz: the plates' where they measure a
    foot, the contact + body-weight model elsewhere."""
    total = np.maximum(mass * (GRAVITY + second_difference(com[:, 2], FPS)), 0.0)
    total = np.where(contact.any(axis=1), total, 0.0)
    grf = np.where(measured, fz, split_grf(total, contact, com, np.stack(ankles, 1), FPS))
    cop = insole_cop(skel, contact, FPS)
    for s in range(2):
        ok = measured[:, s] & np.isfinite(cop_w[:, s, 0]) & (fz[:, s] > CONTACT_N)
        local = rot.quat_apply(rot.quat_conj(feet_q[s]), cop_w[:, s] - ankles[s])
        cop[ok, s, 0] = local[ok, 0]
        cop[ok, s, 1] = (1.0 if s == 0 else -1.0) * local[ok, 1]  # y lateral
        cop[measured[:, s] & ~ok, s] = 0.0
    return grf, cop


def _truth_events(rec: LabRecording, span: slice, fr: _Frames, contact: np.ndarray
                  ) -> tuple[list[tuple[float, int, int]], np.ndarray, str]:
    """Events (t, side, IC/TO) within the session, the contact they imply (T, 2) and where
    they come from: the lab's events, else the imported contact's edges."""
    t_end = fr.times[-1]
    events = [(t - span.start / rec.rate, s, k) for t, s, k in rec.events]
    events = [e for e in events if 0.0 <= e[0] <= t_end]
    if events:
        ev = {side: SideEvents(np.array([t for t, s, k in events if s == i and k == IC]),
                               np.array([t for t, s, k in events if s == i and k == TO]))
              for i, side in enumerate(SIDES)}
        return events, contact_from_events(ev, fr.times), "the lab's events"
    n = contact.shape[0]
    for s in range(2):
        for a, e in contact_runs(contact[:, s]):
            if a > 0:
                events.append(((a - 0.5) / FPS, s, IC))
            if e < n - 1:
                events.append(((e + 0.5) / FPS, s, TO))
    return sorted(events), contact.astype(float), ("plate forces where measured, markers "
                                                    "(Zeni) elsewhere")


def _devices(ms: MarkerSet, b: _Body, coverage: list[float]) -> dict[str, dict[str, Any]]:
    out: dict[str, dict[str, Any]] = {}
    for s, side in enumerate(SIDES):
        if b.arms:
            out[f"{side}_wrist"] = {"model": f"virtual IMU from {ms.name} arm markers, "
                                             "calibrated onto the model arm",
                                    "synthetic": False}
        else:
            out[f"{side}_wrist"] = {
                "model": "SYNTHETIC wrist IMU: no arm markers; forearm of the procedural "
                         "upper-body model on the measured pelvis, shoulder flexion "
                         f"{ARM_SWING_GAIN} x the opposite hip's flexion",
                "synthetic": True}
        out[f"{side}_foot"] = {"model": f"virtual IMU from {ms.name} foot markers",
                               "synthetic": False}
        out[side] = {"model": "virtual insole: force plates where the foot is on one, a "
                              "contact + body-weight model elsewhere",
                     "plate_coverage_pct": coverage[s]}
    return out


def import_c3d(path: str | Path, out: str | Path, *, height_m: float | None = None,
               mass_kg: float | None = None, marker_set: str | Path | None = None,
               up: str | None = None) -> Session:
    """Read a C3D file, build its session and write it to `out` (.npz)."""
    session = lab_session(read_c3d(path, up=up), marker_set, height_m, mass_kg)
    write_session(session, out)
    return session


def import_opensim(trc: str | Path, mot: str | Path, out: str | Path, *,
                   height_m: float | None = None, mass_kg: float | None = None,
                   marker_set: str | Path | None = None, up: str | None = None) -> Session:
    """Read an OpenSim .trc + .mot pair, build its session and write it to `out` (.npz)."""
    session = lab_session(read_opensim(trc, mot, up=up), marker_set, height_m, mass_kg)
    write_session(session, out)
    return session


# ---------------------------------------------------------------- gaitmap: real foot IMUs

GAITMAP_IMU_RATE = 204.8
GAITMAP_MOCAP_RATE = 100.0
GAITMAP_SUBJECT = (1.75, 75.0)  # the example data carries no subject; documented defaults
STILL_GYRO_DPS = 20.0  # a foot whose gyro reads below this (deg/s) for STILL_S is standing
SWING_PEAK_DPS = 150.0  # swing: the toes-up rotation about the foot's y axis exceeds this
TILT_GAIN = 0.05  # complementary correction of the tilt toward gravity while standing still
IMU_LOWPASS_HZ = 8.0
FOOT_ARM_GAIN = 0.45  # rad of shoulder flexion per metre the opposite foot is ahead


def _read_csv_table(path: Path, header_rows: int) -> np.ndarray:
    if not path.is_file():
        raise LabImportError(f"{path}: no such file")
    try:
        return np.genfromtxt(path, delimiter=",", skip_header=header_rows)
    except ValueError as e:
        raise LabImportError(f"{path}: unreadable CSV ({e})") from None


def _stills(gyro_dps: np.ndarray, rate: float) -> np.ndarray:
    """Frames (T,) where the foot stands still: gyro norm below STILL_GYRO_DPS for STILL_S."""
    low = np.linalg.norm(gyro_dps, axis=-1) < STILL_GYRO_DPS
    out = np.zeros_like(low)
    for a, e in contact_runs(low):
        if (e - a + 1) / rate >= STILL_S:
            out[a:e + 1] = True
    return out


def gyro_events(gyro_dps: np.ndarray, rate: float) -> SideEvents:
    """Toe off and initial contact of one foot from its gyroscope (deg/s, foot frame: x toward
    the toes, y left): each swing is a toes-up rotation (ω_y below −SWING_PEAK_DPS); toe off is
    the last upward zero crossing of ω_y before it, initial contact the first after it."""
    wy = gyro_dps[:, 1]
    peaks, _ = find_peaks(-wy, height=SWING_PEAK_DPS, distance=max(1, int(0.5 * rate)))
    ic, to = [], []
    for p in peaks:
        before = np.flatnonzero(wy[:p] > 0)
        after = np.flatnonzero(wy[p:] > 0)
        if before.size and after.size:
            k = before[-1]
            to.append((k + wy[k] / (wy[k] - wy[k + 1])) / rate)
            k = p + after[0] - 1
            ic.append((k + wy[k] / (wy[k] - wy[k + 1])) / rate)
    return SideEvents(np.asarray(ic), np.asarray(to))


def _strapdown(acc: np.ndarray, gyro_dps: np.ndarray, rate: float, q0: np.ndarray,
               still: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Orientation (T, 4) of the sensor in the world (gyro integration from q0, tilt pulled
    toward gravity while still), free acceleration (T, 3) and a zero-velocity-updated
    position (T, 3) with the velocity drift of each movement removed linearly."""
    T = acc.shape[0]
    dq = rot.quat_from_angular_velocity(np.radians(gyro_dps), 1.0 / rate)
    q = np.empty((T, 4))
    q[0] = q0
    for t in range(1, T):
        qt = rot.quat_mul(q[t - 1], dq[t])
        if still[t]:
            up = rot.quat_apply(qt, acc[t] / max(np.linalg.norm(acc[t]), 1e-9))
            fix = np.cross(up, EZ)
            qt = rot.quat_mul(rot.axis_angle_to_quat(TILT_GAIN * fix), qt)
        q[t] = rot.quat_normalize(qt)
    free = rot.quat_apply(q, acc) - GRAVITY * EZ
    vel = np.cumsum(free, axis=0) / rate
    vel[still] = 0.0
    for a, e in contact_runs(~still):
        lo = vel[a - 1] if a > 0 else np.zeros(3)
        hi_raw = np.cumsum(free[a:e + 2], axis=0)[-1] / rate + lo if e + 1 < T else None
        seg = lo + np.cumsum(free[a:e + 1], axis=0) / rate
        if hi_raw is not None:
            ramp = np.linspace(0.0, 1.0, e - a + 1)[:, None]
            seg = seg - ramp * (seg[-1] - 0.0)
        vel[a:e + 1] = seg
    return q, free, np.cumsum(vel, axis=0) / rate


def read_gaitmap(folder: str | Path, height_m: float | None = None,
                 mass_kg: float | None = None) -> Session:
    """A session from gaitmap's example data: its real foot IMUs, calibrated, with insoles
    and wrists modelled from them; truth from its foot markers and hand-labelled events.

    Calibration (DESIGN §6): the first still period gives the tilt (gravity) and, from the
    foot markers, the heading; standing is the rest pose, so the foot segment there is its
    heading alone. Orientation: gyro integration with tilt correction while still; free
    acceleration: rotated to the world, gravity removed. Insoles: contact between the gyro
    events (`gyro_events`), body weight shared by a linear transfer in double support, CoP
    rolling heel→toe. Wrists: SYNTHETIC, the upper-body model on a pelvis midway between the
    zero-velocity-updated foot paths. truth_foot_pos (T, 2, 3) marker foot centres (heel, toe,
    5th metatarsal), truth_events, truth_contact, truth_strides (S, 3) [start s, end s, side]
    between the labelled mid-stances.
    """
    folder = Path(folder)
    imu = _read_csv_table(folder / "imu_sample.csv", 2)
    mocap = _read_csv_table(folder / "mocap_sample.csv", 2)
    events = np.genfromtxt(folder / "stride_events_sample.csv", delimiter=",", names=True,
                           dtype=None, encoding=None)
    height, mass = height_m or GAITMAP_SUBJECT[0], mass_kg or GAITMAP_SUBJECT[1]
    r = GAITMAP_IMU_RATE
    acc = np.stack([imu[:, [1, 3, 5]], imu[:, [2, 4, 6]]], 1)  # (T, 2, 3) m/s², with gravity
    gyr = np.stack([imu[:, [7, 9, 11]], imu[:, [8, 10, 12]]], 1)  # deg/s
    markers = {}
    for s, pre in enumerate(("L", "R")):
        cols = {"TOE": 1 + 6 * 0 + 3 * s, "FCC": 7 + 3 * s}
        markers[f"{pre}_TOE"] = mocap[:, cols["TOE"]:cols["TOE"] + 3] / 1000.0
        markers[f"{pre}_FCC"] = mocap[:, cols["FCC"]:cols["FCC"] + 3] / 1000.0
    markers["R_FM5"] = mocap[:, 13:16] / 1000.0
    markers["L_FM5"] = mocap[:, 16:19] / 1000.0
    T = acc.shape[0]
    times = np.arange(T) / r
    t_mc = np.arange(mocap.shape[0]) / GAITMAP_MOCAP_RATE
    skel = Skeleton(height)
    seg_q, free, zupt, ev = [], [], [], {}
    for s, (side, pre) in enumerate(zip(SIDES, ("L", "R"), strict=True)):
        still = _stills(gyr[:, s], r)
        first = contact_runs(still)[0]
        a0 = acc[first[0]:first[1] + 1, s].mean(axis=0)
        tilt = _min_rotation_to_z(a0)
        k = slice(int(first[0] * GAITMAP_MOCAP_RATE / r), int(first[1] * GAITMAP_MOCAP_RATE / r)
                  + 1)
        fwd = np.nanmean(markers[f"{pre}_TOE"][k] - markers[f"{pre}_FCC"][k], axis=0)
        heading = math.atan2(fwd[1], fwd[0])
        q_h = rot.quat_about_z(np.array(heading))
        # the sensor's forward axis seen in the world after the tilt fix, turned onto `heading`
        x_w = rot.quat_apply(tilt, EX)
        q0 = rot.quat_mul(rot.quat_about_z(np.array(heading - math.atan2(x_w[1], x_w[0]))),
                          tilt)
        q, fa, pos = _strapdown(acc[:, s], gyr[:, s], r, q0, still)
        seg_q.append(rot.quat_mul(rot.quat_mul(q, rot.quat_conj(q0)), q_h))
        free.append(fa)
        zupt.append(pos)
        ev[side] = gyro_events(gyr[:, s], r)
    contact = contact_from_events(ev, times) > 0.5
    # 60 Hz grid
    n = int(math.floor((T - 1) / r * FPS + 1e-6)) + 1
    fr = _Frames(times=np.arange(n) / FPS, src=np.arange(n) / FPS * r)
    feet_q = [rot.quat_normalize(fr.slerp(q)) for q in seg_q]
    feet_acc = [fr.linear(lowpass(a, r, IMU_LOWPASS_HZ)) for a in free]
    feet_pos = [fr.linear(p) for p in zupt]
    c60 = fr.nearest(contact)
    # pelvis and synthetic wrists from the IMU-only foot paths
    mid = 0.5 * (feet_pos[0] + feet_pos[1])
    mid = lowpass(mid, FPS, 1.0)
    h = [rot.heading_angle(q) for q in feet_q]
    heading = np.unwrap(np.arctan2(np.sin(h[0]) + np.sin(h[1]), np.cos(h[0]) + np.cos(h[1])))
    heading = lowpass(heading, FPS, 1.0)
    root = mid + np.array([0.0, 0.0, skel.rest_root_height])
    local = np.tile(rot.identity_quat((NUM_JOINTS,)), (n, 1, 1))
    local[:, 0] = rot.quat_about_z(heading)
    u = np.stack([np.cos(heading), np.sin(heading), np.zeros(n)], -1)
    ahead = ((feet_pos[1] - feet_pos[0]) * u).sum(-1)  # right foot ahead of the left
    ahead = ahead - ahead.mean()
    zero = np.zeros(n)
    upper_body(local, local[:, 0], heading, {
        "rot": zero, "roll": zero, "tilt": zero, "lean": np.full(n, TRUNK_LEAN_RAD),
        "side_lean": zero, "arm_l": FOOT_ARM_GAIN * ahead, "arm_r": -FOOT_ARM_GAIN * ahead})
    pos_fk, glob = skel.fk(local, root)
    imu_ori = rot.quat_normalize(np.stack([glob[:, ELBOW[0]], glob[:, ELBOW[1]], *feet_q], 1))
    imu_acc = np.stack([second_difference(pos_fk[:, WRIST[0]], FPS),
                        second_difference(pos_fk[:, WRIST[1]], FPS), *feet_acc], 1)
    grf = _transfer_grf(c60, mass)
    cop = insole_cop(skel, c60, FPS)
    # truth
    foot_mk = np.stack([np.mean([markers[f"{p}_{m}"] for m in ("TOE", "FCC", "FM5")], axis=0)
                        for p in ("L", "R")], 1)
    foot60 = np.stack([np.stack([np.interp(fr.times, t_mc, foot_mk[:, s, k]) for k in range(3)],
                                -1) for s in range(2)], 1)
    labelled, strides = [], []
    for row in events:
        side = SIDES.index(str(row["foot"]))
        labelled += [(float(row["ic"]) / r, side, IC), (float(row["tc"]) / r, side, TO)]
        strides.append((float(row["start"]) / r, float(row["end"]) / r, side))
    labelled = sorted(set(labelled))
    ev_truth = {side: SideEvents(np.array([t for t, s, k in labelled if s == i and k == IC]),
                                 np.array([t for t, s, k in labelled if s == i and k == TO]))
                for i, side in enumerate(SIDES)}
    devices: dict[str, dict[str, Any]] = {
        f"{side}_foot": {"model": "gaitmap real foot IMU (instep, 204.8 Hz), calibrated on "
                                  "the first still period", "synthetic": False}
        for side in SIDES}
    for side in SIDES:
        devices[f"{side}_wrist"] = {"model": "SYNTHETIC wrist IMU: no arm data; upper-body "
                                             "model on a pelvis between the IMU foot paths",
                                    "synthetic": True}
        devices[side] = {"model": "SYNTHETIC insole: contact from the foot gyro events, body "
                                  "weight shared by a double-support transfer",
                         "plate_coverage_pct": 0.0}
    meta = SessionMeta(subject=Subject(height_m=height, mass_kg=mass), sample_rate_hz=FPS,
                       devices=devices,
                       notes="gaitmap example data: real foot IMUs; subject height/mass "
                             f"{'given' if height_m else 'assumed'} {height} m / {mass} kg")
    truth = {
        "truth_foot_pos": foot60,
        "truth_contact": contact_from_events(ev_truth, fr.times),
        "truth_events": np.array(labelled, dtype=float).reshape(-1, 3),
        "truth_strides": np.array(strides, dtype=float).reshape(-1, 3),
        "truth_imu_foot_pos": np.stack(feet_pos, 1),
    }
    return Session(time=fr.times, imu_ori=imu_ori, imu_acc=imu_acc, insole_grf=grf,
                   insole_cop=cop, insole_contact=c60.astype(float), meta=meta, truth=truth)


def _min_rotation_to_z(v: np.ndarray) -> np.ndarray:
    """The smallest rotation (4,) taking direction v onto +z."""
    a = unit(np.asarray(v, dtype=float))
    axis = np.cross(a, EZ)
    s = np.linalg.norm(axis)
    angle = math.atan2(s, float(a @ EZ))
    return rot.axis_angle_to_quat(axis / max(s, 1e-12) * angle)


def _transfer_grf(contact: np.ndarray, mass: float) -> np.ndarray:
    """Body weight on the feet in contact; through double support it passes linearly from the
    foot that was down first to the one that just landed."""
    T = contact.shape[0]
    grf = np.zeros((T, 2))
    w = mass * GRAVITY
    one = contact[:, 0] ^ contact[:, 1]
    grf[one] = w * contact[one]
    for a, e in contact_runs(contact[:, 0] & contact[:, 1]):
        n = e - a + 1
        ramp = (np.arange(n) + 0.5) / n
        lead = 0 if a > 0 and not contact[a - 1, 0] else 1  # the foot that just landed
        if a == 0:
            lead = 0 if e + 1 < T and not contact[e + 1, 1] else 1
        grf[a:e + 1, lead] = w * ramp
        grf[a:e + 1, 1 - lead] = w * (1 - ramp)
    return grf
