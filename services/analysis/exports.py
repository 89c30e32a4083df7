"""Results in the formats gait labs use: C3D, OpenSim .trc / .mot, BVH and a tidy CSV.

`export(arrays, fmt, subject) -> bytes` takes the RESULT arrays (fps, root_pos, joint_quat,
joint_pos, contact; optionally torque, grf, source) and writes:

* c3d — POINT: the 24 joint centres (mm, our z-up world, SMPL names), the clinical angles as
  Plug-in Gait style angle points (LPelvisAngles, LHipAngles, … : x flexion, y ab/adduction,
  z rotation, degrees) and, with torques and the subject's mass, moment points (LHipMoment, …:
  N·mm/kg like Plug-in Gait); one virtual force platform per foot (type 2, the whole floor,
  plate axes = world axes) whose analog channels carry that foot's GRF with its point of
  application at the ankle's ground projection; Foot Strike / Foot Off events.
* trc — the joint centres, mm, in OpenSim's y-up frame (x forward, y up, z right).
* mot — an OpenSim Storage: the clinical angles (degrees) and, when present, the GRF in
  OpenSim's per-foot form (l_/r_ground_force_vx, vy, vz, px, py, pz: N and m, y up).
* bvh — the SMPL hierarchy with rotations (services.formats.bvh.write_bvh, y up, cm).
* csv — one row per frame: time, root, 24 joint centres (m), angles (deg), contact, GRF, source.
"""

from __future__ import annotations

import csv
import io
import tempfile
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from services.analysis import clinical_angles as ca
from services.analysis.events import SIDES, detect_events
from services.analysis.gait import estimate_height_m
from services.body import rotations as rot
from services.body.skeleton import FOOT_JOINTS, JOINT_NAMES, NUM_JOINTS
from services.formats.c3d import C3dAnalogs, C3dEvent, write_c3d
from services.result import SubjectSize
from services.signals import lowpass

FORMATS = ("c3d", "trc", "mot", "bvh", "csv")
MEDIA_TYPES = {"c3d": "application/octet-stream", "trc": "text/plain", "mot": "text/plain",
               "bvh": "text/plain", "csv": "text/csv"}
PLATE_HALF_SIZE_MM = 50_000.0
MOVING_SPEED = 0.2  # m/s: below it the progression direction is the pelvis heading


def _arrays(arrays: Mapping[str, Any]) -> dict[str, np.ndarray]:
    need = ("fps", "root_pos", "joint_quat", "joint_pos")
    missing = [k for k in need if k not in arrays]
    if missing:
        raise ValueError("export needs the RESULT arrays " + ", ".join(missing))
    a = {k: np.asarray(v, dtype=np.float64) for k, v in arrays.items()}
    T = a["root_pos"].shape[0]
    shapes = {"root_pos": (T, 3), "joint_quat": (T, NUM_JOINTS, 4),
              "joint_pos": (T, NUM_JOINTS, 3), "contact": (T, 2), "grf": (T, 2, 3),
              "torque": (T, NUM_JOINTS - 1, 3), "source": (T,)}
    for k, shape in shapes.items():
        if k in a and a[k].shape != shape:
            raise ValueError(f"{k} has shape {a[k].shape}; expected {shape}")
    if T < 2:
        raise ValueError(f"export needs at least 2 frames, got {T}")
    return a


def _subject(subject: SubjectSize | None, a: dict[str, np.ndarray]) -> tuple[float, float | None]:
    size = SubjectSize.given(subject)
    return size.height_m or estimate_height_m(a["joint_pos"]), size.mass_kg


def progression_heading(root_pos: np.ndarray, pelvis_quat: np.ndarray, fps: float) -> np.ndarray:
    """Walking direction per frame (rad from +x): the low-passed (0.5 Hz) pelvis velocity,
    or the pelvis heading where it moves slower than MOVING_SPEED."""
    vel = np.gradient(np.asarray(root_pos, dtype=float)[:, :2], 1.0 / fps, axis=0)
    vel = lowpass(vel, fps, 0.5) if fps > 2.0 else vel
    moving = np.hypot(vel[:, 0], vel[:, 1]) >= MOVING_SPEED
    return np.where(moving, np.arctan2(vel[:, 1], vel[:, 0]), rot.heading_angle(pelvis_quat))


def frame_angles(a: dict[str, np.ndarray], fps: float) -> dict[str, dict[str, np.ndarray]]:
    """Clinical angles per frame: {side: {joint: (T, 3) degrees}} for pelvis, hip, knee, ankle."""
    joints = ca.joint_angles(a["joint_quat"])
    pelvis = ca.pelvis_angles(a["joint_quat"][:, 0],
                              progression_heading(a["root_pos"], a["joint_quat"][:, 0], fps))
    return {side: {"pelvis": pelvis[side], **{j: joints[j][side] for j in ca.JOINTS}}
            for side in SIDES}


def _frame_moments(a: dict[str, np.ndarray], mass: float | None) -> dict | None:
    if "torque" not in a or mass is None:
        return None
    m = ca.joint_moments(a["torque"], a["joint_quat"], mass)
    return {side: {j: m[j][side] for j in ca.JOINTS} for side in SIDES}


def _ground_point(a: dict[str, np.ndarray]) -> np.ndarray:
    """Point of application (T, 2, 3) per foot: the ankle projected on the floor."""
    p = a["joint_pos"][:, list(FOOT_JOINTS)].copy()
    p[..., 2] = 0.0
    return p


def _c3d_name(side: str, joint: str, kind: str) -> str:
    return f"{side[0].upper()}{joint.capitalize()}{kind}"


def _c3d_analogs(a: dict[str, np.ndarray], fps: float) -> C3dAnalogs:
    """Per foot a virtual type-2 plate over the whole floor carrying that foot's GRF, applied
    at the ankle's ground projection (moments about the plate origin, N·mm)."""
    f = a["grf"]
    cop = _ground_point(a) * 1000.0
    chans, names = [], []
    for s in range(2):
        fx, fy, fz = f[:, s, 0], f[:, s, 1], f[:, s, 2]
        px, py = cop[:, s, 0], cop[:, s, 1]
        chans += [fx, fy, fz, py * fz, -px * fz, px * fy - py * fx]
        names += [f"Force.Fx{s + 1}", f"Force.Fy{s + 1}", f"Force.Fz{s + 1}",
                  f"Moment.Mx{s + 1}", f"Moment.My{s + 1}", f"Moment.Mz{s + 1}"]
    L = PLATE_HALF_SIZE_MM
    corners = np.array([[L, L, 0.0], [-L, L, 0.0], [-L, -L, 0.0], [L, -L, 0.0]])
    return C3dAnalogs(rate=fps, labels=names, values=np.stack(chans),
                      units=["N", "N", "N", "Nmm", "Nmm", "Nmm"] * 2,
                      plate_corners=[corners, corners])


def _c3d_events(a: dict[str, np.ndarray], fps: float) -> list[C3dEvent]:
    if "contact" not in a:
        return []
    ev = detect_events(a["contact"], fps)
    return [C3dEvent(float(t), side.capitalize(), kind, 1 if kind == "Foot Strike" else 2)
            for side in SIDES
            for kind, times in (("Foot Strike", ev[side].initial_contact),
                                ("Foot Off", ev[side].toe_off))
            for t in times]


def _write_c3d(a: dict[str, np.ndarray], fps: float, height: float, mass: float | None,
               path: Path) -> None:
    points = {n: a["joint_pos"][:, j] * 1000.0 for j, n in enumerate(JOINT_NAMES)}
    angles = frame_angles(a, fps)
    angle_labels = [_c3d_name(s, j, "Angles") for s in SIDES for j in ("pelvis", *ca.JOINTS)]
    points.update(zip(angle_labels, [angles[s][j] for s in SIDES for j in ("pelvis", *ca.JOINTS)],
                      strict=True))
    point_params: dict[str, list] = {"ANGLES": angle_labels, "ANGLE_UNITS": ["deg"]}
    moments = _frame_moments(a, mass)
    if moments is not None:
        moment_labels = [_c3d_name(s, j, "Moment") for s in SIDES for j in ca.JOINTS]
        points.update(zip(moment_labels,
                          [moments[s][j] * 1000.0 for s in SIDES for j in ca.JOINTS], strict=True))
        point_params |= {"MOMENTS": moment_labels, "MOMENT_UNITS": ["Nmm"]}
    processing = {"Height": [height * 1000.0]} | ({} if mass is None else {"Bodymass": [mass]})
    write_c3d(path, fps, points, units="mm", point_params=point_params,
              analogs=_c3d_analogs(a, fps) if "grf" in a else None, events=_c3d_events(a, fps),
              params={"SUBJECTS": {"NAMES": ["subject"]}, "PROCESSING": processing})


def _trc(a: dict[str, np.ndarray], fps: float, name: str) -> str:
    from services.formats.opensim import trc_text

    return trc_text({n: a["joint_pos"][:, j] for j, n in enumerate(JOINT_NAMES)}, fps,
                    name=name, units="mm", up="y")


def mot_columns(a: dict[str, np.ndarray], fps: float) -> dict[str, np.ndarray]:
    """The .mot columns (besides time): angles `<joint>_<component>_<l|r>` in degrees, and
    per foot `<l|r>_ground_force_v{x,y,z}` (N) and `_p{x,y,z}` (m) in OpenSim's y-up frame."""
    cols: dict[str, np.ndarray] = {}
    angles = frame_angles(a, fps)
    for joint in ("pelvis", *ca.JOINTS):
        for c, comp in enumerate(ca.ANGLE_COMPONENTS[joint]):
            for side in SIDES:
                cols[f"{joint}_{comp}_{side[0]}"] = angles[side][joint][:, c]
    if "grf" in a:
        from services.formats.axes import up_rotation

        to_opensim = up_rotation("y").T  # ours → OpenSim (x forward, y up, z right)
        f = a["grf"] @ to_opensim.T
        p = _ground_point(a) @ to_opensim.T
        for s, side in enumerate(SIDES):
            for k, axis in enumerate("xyz"):
                cols[f"{side[0]}_ground_force_v{axis}"] = f[:, s, k]
            for k, axis in enumerate("xyz"):
                cols[f"{side[0]}_ground_force_p{axis}"] = p[:, s, k]
    return cols


def _mot(a: dict[str, np.ndarray], fps: float, name: str) -> str:
    cols = mot_columns(a, fps)
    T = a["root_pos"].shape[0]
    data = np.column_stack([np.arange(T) / fps, *cols.values()])
    head = [name, "version=1", f"nRows={T}", f"nColumns={data.shape[1]}", "inDegrees=yes",
            "endheader", "\t".join(["time", *cols])]
    body = ["\t".join(f"{v:.6f}" for v in row) for row in data]
    return "\n".join(head + body) + "\n"


def _bvh(a: dict[str, np.ndarray], fps: float, height: float, mass: float | None,
         path: Path) -> None:
    from services.formats.bvh import write_bvh
    from services.motion.clip import Motion

    motion = Motion(fps=fps, root_pos=a["root_pos"], local_quat=rot.quat_normalize(
        a["joint_quat"]), height_m=height, mass_kg=mass or 70.0)
    write_bvh(motion, path)


def csv_table(a: dict[str, np.ndarray], fps: float) -> tuple[list[str], np.ndarray]:
    """Column names and the (T, C) values of the CSV export."""
    T = a["root_pos"].shape[0]
    names = ["frame", "time_s", "root_x_m", "root_y_m", "root_z_m"]
    cols = [np.arange(T), np.arange(T) / fps, *a["root_pos"].T]
    for j, n in enumerate(JOINT_NAMES):
        names += [f"{n}_{k}_m" for k in "xyz"]
        cols += list(a["joint_pos"][:, j].T)
    angles = frame_angles(a, fps)
    for side in SIDES:
        for joint in ("pelvis", *ca.JOINTS):
            for c, comp in enumerate(ca.ANGLE_COMPONENTS[joint]):
                names.append(f"{side}_{joint}_{comp}_deg")
                cols.append(angles[side][joint][:, c])
    if "contact" in a:
        names += ["contact_left", "contact_right"]
        cols += list(a["contact"].T)
    if "grf" in a:
        for s, side in enumerate(SIDES):
            names += [f"grf_{side}_{k}_n" for k in "xyz"]
            cols += list(a["grf"][:, s].T)
    if "source" in a:
        names.append("source")
        cols.append(a["source"])
    return names, np.column_stack(cols)


def _csv(a: dict[str, np.ndarray], fps: float) -> str:
    names, values = csv_table(a, fps)
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(names)
    for row in values:
        w.writerow([f"{v:.6g}" for v in row])
    return buf.getvalue()


def export(arrays: Mapping[str, Any], fmt: str, subject: SubjectSize | None = None,
           name: str = "grip") -> bytes:
    """The run's arrays in format `fmt` (one of FORMATS), as the file's bytes.

    subject: height and mass (the height estimated from the joint positions when absent;
    moments need the mass)."""
    fmt = fmt.lower().lstrip(".")
    if fmt not in FORMATS:
        raise ValueError(f"format {fmt!r} is not one of {', '.join(FORMATS)}")
    a = _arrays(arrays)
    fps = float(a["fps"].reshape(-1)[0])
    if not fps > 0:
        raise ValueError(f"fps={fps} must be positive")
    height, mass = _subject(subject, a)
    if fmt == "trc":
        return _trc(a, fps, f"{name}.trc").encode()
    if fmt == "mot":
        return _mot(a, fps, name).encode()
    if fmt == "csv":
        return _csv(a, fps).encode()
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / f"{name}.{fmt}"
        if fmt == "c3d":
            _write_c3d(a, fps, height, mass, path)
        else:
            _bvh(a, fps, height, mass, path)
        return path.read_bytes()
