"""`grip eval lab`: the platform run on real gait-lab recordings, scored against the lab.

Each recording is imported (services.lab) into a session of virtual wearables with
the lab's truth, processed by the platform (services.pipeline; without DynamicsNet weights,
every stage but dynamics), and scored:

* pelvis trajectory: mean 3-D error of the root after aligning its xy to the truth's at the
  first frame (DESIGN §6), m;
* walking speed, cadence, stride length: gait.analyse on the platform's output against the
  same analysis of the lab truth (marker pelvis and ankles, contact from the lab's events),
  |error| in %;
* vGRF: RMSE per foot over the simulated frames (source 0) in which a force plate measures
  that foot, both signals 7 Hz low-passed over each such stretch, % body weight (a recovered
  frame's GRF is the insoles', which the import builds from these plates);
* contact timing: initial-contact and toe-off times from the platform's contact against the
  lab's events (nearest within EVENT_TOLERANCE_S), mean |error| in ms;
* hip, knee, ankle sagittal angles (clinical_angles) against the lab model's, RMSE in
  degrees; joint moments per kg against the lab's, RMSE in N·m/kg (needs simulated torques).

The simulation is chaotic: the same recording started a few frames later can fall at other
moments and take other strides. Each gait-lab recording is therefore also run from
START_OFFSETS_S later starts (`trim_start`), and the spread of the scores over all starts is
reported beside the first run's.

The gaitmap recording (real foot IMUs, no plates, no pelvis) is scored on contact timing and
foot trajectory: per labelled stride (mid-stance to mid-stance) the stride length error and
the RMSE of the foot path (start-aligned) against the foot markers; the IMU-only
zero-velocity-updated foot path is shown beside it as the raw sensors' reference.
"""

from __future__ import annotations

import tempfile
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from services.analysis import clinical_angles as ca
from services.analysis.events import SIDES, detect_events, match_events
from services.analysis.gait import analyse
from services.analysis.metrics import align_xy
from services.result import Result, SubjectSize
from services.sensors.format import SESSION_ARRAYS, Session, write_session
from services.signals import GRAVITY, contact_runs, lowpass

EVENT_TOLERANCE_S = 0.15
ACCEPTANCE = {"speed_err_pct": 5.0, "cadence_err_pct": 5.0, "stride_length_err_pct": 5.0,
              "vgrf_rmse_pct_bw": 12.0, "ic_err_ms": 50.0, "to_err_ms": 50.0}
GAIT_KEYS = {"speed_mps": "speed_err_pct", "cadence_spm": "cadence_err_pct",
             "stride_length_m": "stride_length_err_pct"}
START_OFFSETS_S = (0.15, 0.3, 0.45, 0.6)
SPREAD_KEYS = ("frames_simulated_pct", "speed_err_pct", "cadence_err_pct",
               "stride_length_err_pct", "vgrf_rmse_pct_bw")


def realdata_dir() -> Path:
    """The shared real recordings: GRIP_REALDATA_DIR (default ../shared/realdata beside the
    repository)."""
    from services.settings import get_settings

    return get_settings().realdata_dir


@dataclass(frozen=True)
class Recording:
    """One recording to score: a C3D file, an OpenSim pair, or a gaitmap folder."""

    name: str
    kind: str  # "c3d" | "opensim" | "opensim_from_c3d" | "gaitmap" | "control"
    paths: tuple[Path, ...]


CONTROL = Recording("synthetic control", "control", ())


def default_recordings(root: Path | None = None) -> list[Recording]:
    """The control (a known procedural walk through the same C3D import, lab.control) and
    every shared real recording."""
    return [CONTROL, *shared_recordings(root)]


def shared_recordings(root: Path | None = None) -> list[Recording]:
    """Every recording under the shared folder: each .c3d; each .mot GRF file paired with its
    .trc, or else with the C3D of the same trial (markers rewritten as .trc, so the OpenSim
    path is exercised on the real GRF); each folder with gaitmap's imu_sample.csv."""
    root = root or realdata_dir()
    out: list[Recording] = []
    for p in sorted(root.rglob("*.c3d")):
        out.append(Recording(p.stem, "c3d", (p,)))
    for mot in sorted(root.rglob("*.mot")):
        trc = mot.with_suffix(".trc")
        c3d = [c for c in mot.parent.glob("*.c3d") if mot.stem.startswith(c.stem)]
        if trc.exists():
            out.append(Recording(mot.stem, "opensim", (trc, mot)))
        elif c3d:
            out.append(Recording(f"{mot.stem} (OpenSim)", "opensim_from_c3d", (c3d[0], mot)))
    for imu in sorted(root.rglob("imu_sample.csv")):
        out.append(Recording(imu.parent.name, "gaitmap", (imu.parent,)))
    return out


def recordings_from_paths(paths: list[Path]) -> list[Recording]:
    """Recordings named on the command line: .c3d files, .trc + .mot pairs (by stem, or the
    only two), and gaitmap folders."""
    paths = [Path(p) for p in paths]
    missing = [str(p) for p in paths if not p.exists()]
    if missing:
        raise FileNotFoundError("no such file: " + ", ".join(missing))
    out = [Recording(p.stem, "c3d", (p,)) for p in paths if p.suffix.lower() == ".c3d"]
    trcs = [p for p in paths if p.suffix.lower() == ".trc"]
    mots = [p for p in paths if p.suffix.lower() in (".mot", ".sto")]
    for trc in trcs:
        mot = next((m for m in mots if m.stem.startswith(trc.stem)), None)
        if mot is None and len(trcs) == 1 and len(mots) == 1:
            mot = mots[0]
        if mot is None:
            raise ValueError(f"{trc}: no .mot GRF file to pair it with")
        out.append(Recording(trc.stem, "opensim", (trc, mot)))
    for d in (p for p in paths if p.is_dir()):
        if not (d / "imu_sample.csv").exists():
            raise ValueError(f"{d}: not a gaitmap folder (no imu_sample.csv)")
        out.append(Recording(d.name, "gaitmap", (d,)))
    if not out:
        raise ValueError("give .c3d files, .trc + .mot pairs or gaitmap folders")
    return out


def import_recording(rec: Recording, workdir: Path) -> Session:
    """The recording's session (services.lab)."""
    from services import lab

    if rec.kind == "c3d":
        return lab.lab_session(lab.read_c3d(rec.paths[0]))
    if rec.kind == "opensim":
        return lab.lab_session(lab.read_opensim(*rec.paths))
    if rec.kind == "opensim_from_c3d":
        c3d = lab.read_c3d(rec.paths[0])
        trc = lab.write_trc(c3d.markers, c3d.rate, workdir / f"{rec.paths[0].stem}.trc",
                            t0=c3d.t0, units="mm", up="y")
        os_rec = lab.read_opensim(trc, rec.paths[1])
        os_rec.events, os_rec.outputs, os_rec.moment_scale = (c3d.events, c3d.outputs,
                                                               c3d.moment_scale)
        return lab.lab_session(os_rec, height_m=c3d.height_m, mass_kg=c3d.mass_kg)
    if rec.kind == "gaitmap":
        return lab.read_gaitmap(rec.paths[0])
    if rec.kind == "control":
        from services.lab.control import control_angles, control_trial, write_c3d

        trial = control_trial()
        session = lab.lab_session(lab.read_c3d(write_c3d(trial, workdir / "control.c3d")))
        session.truth["truth_lab_angles"] = control_angles(trial, session.num_frames)
        return session
    raise ValueError(f"unknown recording kind {rec.kind!r}")


@dataclass
class PlatformRun:
    """The platform's RESULT arrays for one session and which stages produced them."""

    arrays: Result
    stages: list[str]
    note: str = ""


def run_platform(session_path: Path) -> PlatformRun:
    """services.pipeline on a session, without the render stage; without shipped DynamicsNet
    weights without dynamics too (the kinematic baseline: no torques, no simulated GRF,
    contact = insoles)."""
    from services import pipeline
    from services.settings import get_settings

    if (get_settings().weights_dir / "dynamics.pt").exists():
        result = pipeline.process(session_path)  # no video: every stage but render
        return PlatformRun(result.arrays, list(result.timings))
    baseline = [n for n in pipeline.stage_names() if n != "dynamics"]
    result = pipeline.process(session_path, stages=baseline)
    return PlatformRun(result.arrays, list(result.timings),
                       "no DynamicsNet weights: kinematic baseline only")


# ---------------------------------------------------------------- scores


def _pct(pred: float | None, truth: float | None) -> float | None:
    if pred is None or truth is None or truth == 0:
        return None
    return 100.0 * abs(pred - truth) / abs(truth)


def _runs_lowpass(x: np.ndarray, fps: float) -> np.ndarray:
    """7 Hz low-pass of each finite run of a 1-D signal (NaN elsewhere)."""
    out = np.full_like(x, np.nan)
    for a, e in contact_runs(np.isfinite(x)):
        out[a:e + 1] = lowpass(x[a:e + 1], fps)
    return out


def event_errors(contact: np.ndarray, truth_events: np.ndarray,
                 fps: float) -> dict[str, Any]:
    """Mean |error| (ms) of IC and TO from a contact signal against truth events (E, 3)."""
    ev = detect_events(contact, fps)
    out: dict[str, Any] = {}
    for kind, name, key in ((0, "initial_contact", "ic"), (1, "toe_off", "to")):
        errs, total = [], 0
        for s, side in enumerate(SIDES):
            truth = truth_events[(truth_events[:, 1] == s) & (truth_events[:, 2] == kind), 0]
            total += len(truth)
            errs += list(match_events(getattr(ev[side], name), truth, EVENT_TOLERANCE_S))
        e = np.abs(np.asarray(errs)) * 1000.0
        out[f"{key}_err_ms"] = float(e.mean()) if e.size else None
        out[f"{key}_bias_ms"] = float(np.mean(errs) * 1000.0) if errs else None
        out[f"{key}_matched"] = f"{len(errs)}/{total}"
    return out


def _truth_arrays(s: Session) -> dict[str, np.ndarray]:
    t = s.truth
    return {"fps": np.array(s.fps), "root_pos": t["truth_root_pos"],
            "joint_quat": t["truth_joint_quat"], "joint_pos": t["truth_joint_pos"],
            "contact": t["truth_contact"]}


def score(session: Session, pred: dict[str, np.ndarray]) -> dict[str, Any]:
    """Scores of the platform's arrays `pred` against a lab session's truth."""
    t = session.truth
    fps = session.fps
    subject = SubjectSize(session.meta.subject.height_m, session.meta.subject.mass_kg)
    T = min(len(pred["root_pos"]), len(t["truth_root_pos"]))
    out: dict[str, Any] = {"frames": T, "duration_s": round(T / fps, 2)}
    root = np.asarray(pred["root_pos"][:T], float)
    truth_root = t["truth_root_pos"][:T]
    root = root + align_xy(root, truth_root)
    err = np.linalg.norm(root - truth_root, axis=-1)
    out["pelvis_err_m"] = float(err.mean())
    out["pelvis_err_end_m"] = float(err[-1])
    out["frames_simulated_pct"] = (100.0 * float((np.asarray(pred["source"][:T]) < 0.5).mean())
                                   if "source" in pred and "torque" in pred else None)
    p_gait = analyse({k: np.asarray(v)[:T] if np.ndim(v) else v for k, v in pred.items()},
                     subject)
    t_gait = analyse({k: v[:T] if np.ndim(v) else v for k, v in _truth_arrays(session).items()},
                     subject)
    for key, name in GAIT_KEYS.items():
        out[f"lab_{key}"] = t_gait[key]
        out[f"platform_{key}"] = p_gait[key]
        out[name] = _pct(p_gait[key], t_gait[key])
    out["strides_platform"] = sum(p_gait["n_strides"].values())
    out["strides_lab"] = sum(t_gait["n_strides"].values())
    out |= event_errors(np.asarray(pred["contact"][:T]), t["truth_events"], fps)
    sim = np.asarray(pred.get("source", np.zeros(T)), float)[:T] < 0.5  # simulated frames
    out["vgrf_rmse_pct_bw"] = None
    if "grf" in pred and np.isfinite(t["truth_grf"]).any():
        bw = subject.mass_kg * GRAVITY
        tz = t["truth_grf"][:T]
        pz = np.where(np.isfinite(tz), np.asarray(pred["grf"][:T, :, 2], float), np.nan)
        pz = np.stack([_runs_lowpass(pz[:, s], fps) for s in range(2)], 1)
        tz = np.stack([_runs_lowpass(tz[:, s], fps) for s in range(2)], 1)
        # simulated frames only: a recovered frame's GRF is the insoles' force, which an
        # imported recording builds from these very plates
        ok = np.isfinite(tz) & sim[:, None]
        out["vgrf_frames"] = int(ok.sum())
        if ok.any():
            out["vgrf_rmse_pct_bw"] = float(100.0 * np.sqrt(((pz - tz)[ok] ** 2).mean()) / bw)
    lab_angles = t.get("truth_lab_angles")
    angles = ca.joint_angles(np.asarray(pred["joint_quat"][:T], float))
    for j, joint in enumerate(ca.JOINTS):
        out[f"{joint}_rmse_deg"] = None
        if lab_angles is None:
            continue
        d = [angles[joint][side][:, 0] - lab_angles[:T, s, j + 1, 0]
             for s, side in enumerate(SIDES)]
        d = np.concatenate(d)
        if np.isfinite(d).any():
            out[f"{joint}_rmse_deg"] = float(np.sqrt(np.nanmean(d ** 2)))
    lab_m = t.get("truth_lab_moments")
    for joint in ca.JOINTS:
        out[f"{joint}_moment_rmse"] = None
    if "torque" in pred and lab_m is not None and np.isfinite(lab_m).any():
        m = ca.joint_moments(np.asarray(pred["torque"][:T], float),
                             np.asarray(pred["joint_quat"][:T], float), subject.mass_kg)
        for j, joint in enumerate(ca.JOINTS):
            d = np.concatenate([(m[joint][side][:, 0] - lab_m[:T, s, j, 0])[sim]
                                for s, side in enumerate(SIDES)])
            if np.isfinite(d).any():
                out[f"{joint}_moment_rmse"] = float(np.sqrt(np.nanmean(d ** 2)))
    return out


def trim_start(session: Session, frames: int) -> Session:
    """The session from frame `frames` on: time restarts at 0, per-frame truth arrays are cut
    and the truth events (time s, side, kind) shifted, those before the new start dropped."""
    T = session.num_frames
    if not 0 <= frames < T:
        raise ValueError(f"cannot start at frame {frames} of a {T}-frame session")
    truth: dict[str, np.ndarray] = {}
    for key, v in session.truth.items():
        if key == "truth_events":
            ev = np.array(v, dtype=float)
            ev[:, 0] -= frames / session.fps
            truth[key] = ev[ev[:, 0] >= 0.0]
        elif np.ndim(v) and np.shape(v)[0] == T:
            truth[key] = v[frames:]
        else:
            truth[key] = v
    arrays = {n: getattr(session, n)[frames:] for n in SESSION_ARRAYS}
    arrays["time"] = arrays["time"] - session.time[frames]
    return Session(**arrays, meta=session.meta, truth=truth)


def import_fidelity(session: Session) -> dict[str, Any]:
    """How well the marker-built SMPL segments reproduce the lab model's sagittal angles
    (RMSE, degrees) and the imported contact its events: the floor under the scores."""
    t = session.truth
    out: dict[str, Any] = {}
    lab_angles = t.get("truth_lab_angles")
    if lab_angles is not None and "truth_joint_quat" in t:
        angles = ca.joint_angles(t["truth_joint_quat"])
        for j, joint in enumerate(ca.JOINTS):
            d = np.concatenate([angles[joint][side][:, 0] - lab_angles[:, s, j + 1, 0]
                                for s, side in enumerate(SIDES)])
            out[f"{joint}_rmse_deg"] = (float(np.sqrt(np.nanmean(d ** 2)))
                                        if np.isfinite(d).any() else None)
    out |= event_errors(session.insole_contact, t["truth_events"], session.fps)
    return out


def _foot_scores(feet: np.ndarray, truth: np.ndarray, strides: np.ndarray,
                 fps: float) -> dict[str, float | None]:
    length_err, path_rmse = [], []
    for t0, t1, side in strides:
        a, b = int(round(t0 * fps)), int(round(t1 * fps))
        s = int(side)
        if b >= len(feet) or b - a < 3:
            continue
        p = feet[a:b + 1, s, :2] - feet[a, s, :2]
        q = truth[a:b + 1, s, :2] - truth[a, s, :2]
        if not np.isfinite(q).all():
            continue
        lp, lq = float(np.linalg.norm(p[-1])), float(np.linalg.norm(q[-1]))
        length_err.append(100.0 * abs(lp - lq) / max(lq, 1e-9))
        path_rmse.append(float(np.sqrt(((p - q) ** 2).sum(-1).mean())))
    return {"stride_length_err_pct": float(np.mean(length_err)) if length_err else None,
            "foot_path_rmse_m": float(np.mean(path_rmse)) if path_rmse else None,
            "strides": len(length_err)}


def score_gaitmap(session: Session, pred: dict[str, np.ndarray]) -> dict[str, Any]:
    """Contact timing and foot trajectory of the platform on the gaitmap recording."""
    from services.body.skeleton import FOOT_JOINTS

    t = session.truth
    fps = session.fps
    T = min(len(pred["root_pos"]), len(t["truth_foot_pos"]))
    out: dict[str, Any] = {"frames": T, "duration_s": round(T / fps, 2)}
    out |= event_errors(np.asarray(pred["contact"][:T]), t["truth_events"], fps)
    feet = np.asarray(pred["joint_pos"][:T], float)[:, list(FOOT_JOINTS)]
    plat = _foot_scores(feet, t["truth_foot_pos"][:T], t["truth_strides"], fps)
    imu = _foot_scores(t["truth_imu_foot_pos"][:T], t["truth_foot_pos"][:T],
                       t["truth_strides"], fps)
    out |= {f"foot_{k}": v for k, v in plat.items()}
    out |= {f"imu_zupt_{k}": v for k, v in imu.items()}
    return out


# ---------------------------------------------------------------- running and reporting


@dataclass
class Row:
    """One recording's outcome."""

    recording: Recording
    scores: dict[str, Any] = field(default_factory=dict)
    fidelity: dict[str, Any] = field(default_factory=dict)
    devices: dict[str, Any] = field(default_factory=dict)
    notes: str = ""
    stages: list[str] = field(default_factory=list)
    error: str = ""
    starts: dict[float, dict[str, Any]] = field(default_factory=dict)  # offset s: its scores


def evaluate(recordings: list[Recording],
             predict: Callable[[Path], PlatformRun] | None = None,
             workdir: Path | None = None,
             start_offsets_s: tuple[float, ...] = START_OFFSETS_S) -> list[Row]:
    """Import, run (`predict`, default `run_platform`) and score each recording, and each
    gait-lab recording again from each later start in `start_offsets_s`; failures are
    recorded in the rows, not raised."""
    predict = predict or run_platform
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        work = Path(workdir or tmp)
        for rec in recordings:
            row = Row(rec)
            try:
                session = import_recording(rec, work)
            except (ValueError, OSError) as e:
                row.error = f"import failed: {e}"
                rows.append(row)
                continue
            row.devices = session.meta.devices
            row.notes = session.meta.notes
            path = write_session(session, work / f"{_slug(rec.name)}.npz")
            if rec.kind != "gaitmap":
                row.fidelity = import_fidelity(session)
            try:
                run = predict(path)
            except Exception as e:  # one recording's failure must not stop the others
                row.error = f"platform not run: {type(e).__name__}: {e}"
                rows.append(row)
                continue
            row.stages = run.stages
            if run.note:
                row.notes += f"; {run.note}"
            row.scores = (score_gaitmap if rec.kind == "gaitmap" else score)(session, run.arrays)
            if rec.kind != "gaitmap":
                for k, offset in enumerate(start_offsets_s):
                    try:
                        later = trim_start(session, int(round(offset * session.fps)))
                        p = write_session(later, work / f"{_slug(rec.name)}_start{k + 1}.npz")
                        row.starts[offset] = score(later, predict(p).arrays)
                    except Exception as e:  # noqa: BLE001 (reported with the spread)
                        row.notes += f"; start +{offset:g} s not run: {type(e).__name__}: {e}"
            rows.append(row)
    return rows


def _slug(name: str) -> str:
    return "".join(c if c.isalnum() else "_" for c in name)
