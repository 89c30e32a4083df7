"""`grip eval lab --window S`: the kinematic estimate on short trials.

A clinic compares the platform with its lab on short trials that start mid-walk. This benchmark
cuts every recording into overlapping windows of S seconds, each starting at a random (seeded)
phase of the gait cycle, and processes each window alone through the kinematic estimate
(KinematicsNet with the foot-odometry fusion; physics is not part of what is measured here), and
once more without the fusion (the network's own velocity). Per window, against the lab's truth
cut the same way:

* speed, cadence, stride length: `gait.analyse` of the estimate (integrated root, forward
  kinematics, the insoles' contact) against the same analysis of the truth, |error| in %;
  a window in which no complete stride qualifies has no such score;
* path speed: the horizontal distance from the window's first to its last frame over its
  duration, estimate against truth, |error| in % (defined for every window that moves).

Reported per recording and pooled: the median and the 90th percentile over windows. Window
starts: n = 1 + ceil((T − S) / (S · HOP_FRACTION)) windows (overlapping by 1 − HOP_FRACTION),
start k drawn uniformly within the k-th of n equal slices of [0, T − S]; the slices are shorter
than a stride, so the starts fall at any phase of the gait cycle.

The gaitmap recording (real foot IMUs, no pelvis markers) is scored per labelled stride inside
the window (mid-stance to mid-stance): stride length from the platform's ankles against the foot
markers, speed as that length over the stride's time.

The same runs on SYNTHETIC_CLIPS synthetic clips of S seconds cut from procedural walks at a
random time after the third heel strike (so they start and end mid-stride).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from services.analysis.gait import analyse
from services.body.skeleton import FOOT_JOINTS, Skeleton
from services.result import SubjectSize
from services.sensors.format import SESSION_ARRAYS, Session

WINDOW_SEED = 17
HOP_FRACTION = 0.25
SYNTHETIC_CLIPS = 40
SYNTHETIC_SEED = 1717
METRICS = ("speed_err_pct", "cadence_err_pct", "stride_length_err_pct", "path_speed_err_pct")
MODES = ("fused", "network")
MIN_PATH_M = 0.2  # a window that moves less has no path-speed score


def cut(session: Session, first: int, frames: int) -> Session:
    """Frames first .. first + frames − 1 of a session: time restarts at 0, per-frame truth
    arrays are cut alike, truth events shifted and those outside the window dropped."""
    T = session.num_frames
    if not (first >= 0 and frames >= 2 and first + frames <= T):
        raise ValueError(f"cannot cut frames {first}..{first + frames - 1} of a {T}-frame "
                         "session")
    stop = first + frames
    duration = (frames - 1) / session.fps
    truth: dict[str, np.ndarray] = {}
    for key, v in session.truth.items():
        if key in ("truth_events", "truth_strides"):
            ev = np.array(v, dtype=float).reshape(-1, 3)
            ev[:, 0] -= first / session.fps
            if key == "truth_strides":
                ev[:, 1] -= first / session.fps
                truth[key] = ev[(ev[:, 0] >= 0.0) & (ev[:, 1] <= duration)]
            else:
                truth[key] = ev[(ev[:, 0] >= 0.0) & (ev[:, 0] <= duration)]
        elif np.ndim(v) and np.shape(v)[0] == T:
            truth[key] = v[first:stop]
        else:
            truth[key] = v
    arrays = {n: getattr(session, n)[first:stop] for n in SESSION_ARRAYS}
    arrays["time"] = arrays["time"] - session.time[first]
    return Session(**arrays, meta=session.meta, truth=truth)


def window_starts(frames: int, fps: float, window_s: float,
                  rng: np.random.Generator) -> list[int]:
    """First frames of the windows of a `frames`-long recording (see the module docstring);
    empty when the recording is shorter than one window."""
    if not window_s > 0:
        raise ValueError(f"window={window_s} s must be positive")
    w = int(round(window_s * fps))
    room = frames - w
    if room < 0:
        return []
    n = 1 + math.ceil(room / max(1.0, window_s * HOP_FRACTION * fps))
    edges = np.linspace(0.0, room, n + 1)
    return sorted({int(math.floor(rng.uniform(edges[k], edges[k + 1]) + 0.5))
                   for k in range(n)})


def kinematic_arrays(session: Session, model: Any, odometry: bool) -> dict[str, np.ndarray]:
    """The kinematic stage's RESULT arrays for a session (as services.pipeline builds them
    without physics): integrated root, forward kinematics, the insoles' contact."""
    from services.kinematics.infer import estimate

    est = estimate(session, model, odometry=odometry)
    skel = Skeleton(session.meta.subject.height_m)
    start = np.array([0.0, 0.0, -est.joint_rel[0, :, 2].min() + skel.ankle_height])
    root = est.integrated_root(start)
    joint_pos, _ = skel.fk(est.local_quat, root)
    return {"fps": np.array(session.fps), "root_pos": root, "joint_quat": est.local_quat,
            "joint_pos": joint_pos, "contact": session.insole_contact,
            "network_filled": np.array(np.nan if est.network_filled is None
                                       else est.network_filled)}


def _pct(pred: float | None, truth: float | None) -> float | None:
    if pred is None or truth is None or not truth:
        return None
    return 100.0 * abs(pred - truth) / abs(truth)


def _path_speed(root: np.ndarray, fps: float) -> float:
    return float(np.linalg.norm(root[-1, :2] - root[0, :2]) * fps / (len(root) - 1))


def gait_errors(session: Session, pred: dict[str, np.ndarray]) -> dict[str, float | None]:
    """Speed, cadence, stride-length and path-speed errors (%) of `pred` on a window with
    pelvis truth (lab or synthetic)."""
    t = session.truth
    subject = SubjectSize(session.meta.subject.height_m, session.meta.subject.mass_kg)
    truth = {"fps": np.array(session.fps), "root_pos": t["truth_root_pos"],
             "joint_quat": t["truth_joint_quat"], "joint_pos": t["truth_joint_pos"],
             "contact": t["truth_contact"]}
    p, q = analyse(pred, subject), analyse(truth, subject)
    out = {"speed_err_pct": _pct(p["speed_mps"], q["speed_mps"]),
           "cadence_err_pct": _pct(p["cadence_spm"], q["cadence_spm"]),
           "stride_length_err_pct": _pct(p["stride_length_m"], q["stride_length_m"])}
    truth_path = t["truth_root_pos"][:, :2]
    moved = np.linalg.norm(truth_path[-1] - truth_path[0]) >= MIN_PATH_M
    out["path_speed_err_pct"] = (_pct(_path_speed(pred["root_pos"], session.fps),
                                      _path_speed(t["truth_root_pos"], session.fps))
                                 if moved else None)
    return out


def gaitmap_errors(session: Session, pred: dict[str, np.ndarray]) -> dict[str, float | None]:
    """Stride length and speed errors (%) per labelled stride in the window (mean), the
    cadence from the platform's stride times against the labelled ones."""
    t = session.truth
    fps = session.fps
    feet = np.asarray(pred["joint_pos"], float)[:, list(FOOT_JOINTS)]
    marks = t["truth_foot_pos"]
    len_err = []
    for t0, t1, side in np.asarray(t.get("truth_strides", np.zeros((0, 3)))).reshape(-1, 3):
        a, b, s = int(round(t0 * fps)), int(round(t1 * fps)), int(side)
        if b >= len(feet) or b - a < 3 or not np.isfinite(marks[[a, b], s]).all():
            continue
        lp = float(np.linalg.norm(feet[b, s, :2] - feet[a, s, :2]))
        lq = float(np.linalg.norm(marks[b, s, :2] - marks[a, s, :2]))
        if lq < 0.1:
            continue
        len_err.append(100.0 * abs(lp - lq) / lq)
    # over the same stride time the speed error is the stride-length error
    mean = float(np.mean(len_err)) if len_err else None
    return {"speed_err_pct": mean, "cadence_err_pct": None,
            "stride_length_err_pct": mean, "path_speed_err_pct": None}


@dataclass
class WindowRow:
    """One recording's windows: per mode (fused, network) one score dict per window."""

    name: str
    kind: str
    duration_s: float
    starts_s: list[float] = field(default_factory=list)
    scores: dict[str, list[dict[str, float | None]]] = field(
        default_factory=lambda: {m: [] for m in MODES})
    network_filled: list[float] = field(default_factory=list)
    whole: dict[str, dict[str, float | None]] = field(default_factory=dict)
    error: str = ""


def score_windows(name: str, kind: str, session: Session, window_s: float, model: Any,
                  rng: np.random.Generator, whole: bool = True) -> WindowRow:
    """Every window of one session, processed alone, fused and network-only; with `whole`
    the whole session too (the network-only figure of a full recording)."""
    errors = gaitmap_errors if kind == "gaitmap" else gait_errors
    row = WindowRow(name, kind, round(session.duration, 2))
    if whole:
        row.whole = {m: errors(session, kinematic_arrays(session, model, m == "fused"))
                     for m in MODES}
    w = int(round(window_s * session.fps))
    for first in window_starts(session.num_frames, session.fps, window_s, rng):
        win = cut(session, first, w)
        row.starts_s.append(round(first / session.fps, 3))
        for mode in MODES:
            arrays = kinematic_arrays(win, model, mode == "fused")
            row.scores[mode].append(errors(win, arrays))
            if mode == "fused":
                row.network_filled.append(float(arrays["network_filled"]))
    return row


def synthetic_clip(seed: int, window_s: float) -> Session:
    """A synthetic clip of window_s seconds, cut from a procedural walk (random subject and
    gait, sensor noise on) at a random time after its third heel strike."""
    from services.motion.activities import Stand, Walk, draw_gait, draw_pathology, draw_subject
    from services.motion.procedural import generate
    from services.sensors.noise import NoiseModel
    from services.sensors.synth import motion_to_session
    from services.signals import contact_runs

    rng = np.random.default_rng(seed)
    subject = draw_subject(rng)
    gait = draw_gait(rng, subject, draw_pathology(rng))
    steps = max(8, math.ceil((window_s + 4.0) * gait.cadence / 60.0) + 4)
    motion = generate([Stand(0.5), Walk(steps, gait, lead=int(rng.integers(2)))], subject,
                      heading=float(rng.uniform(-math.pi, math.pi)))
    session = motion_to_session(motion, NoiseModel(), rng)
    strikes = sorted(a for s in (0, 1) for a, _ in contact_runs(session.insole_contact[:, s])
                     if a > 0)
    w = int(round(window_s * session.fps))
    lo, hi = strikes[2], strikes[-2] - w  # steady walking, before the closing steps
    if hi <= lo:
        raise ValueError(f"synthetic walk {seed} too short for a {window_s} s clip")
    return cut(session, int(rng.integers(lo, hi)), w)


def stats(values: list[float | None]) -> tuple[float | None, float | None, int]:
    """Median, 90th percentile and count of the defined values."""
    v = np.array([x for x in values if x is not None], dtype=float)
    if not v.size:
        return None, None, 0
    return float(np.median(v)), float(np.percentile(v, 90)), int(v.size)


def pooled(rows: list[WindowRow], mode: str, metric: str) -> tuple[float | None, ...]:
    """stats over every window of the rows."""
    return stats([sc[metric] for r in rows for sc in r.scores[mode]])


def evaluate_windows(recordings: list, window_s: float, model: Any = None,
                     seed: int = WINDOW_SEED, synthetic: int = SYNTHETIC_CLIPS
                     ) -> tuple[list[WindowRow], WindowRow]:
    """The window benchmark on recordings (validation.Recording; the control skipped: the
    synthetic clips stand for it) and on `synthetic` synthetic clips; failures are recorded
    in the rows, not raised."""
    import tempfile
    from pathlib import Path

    from services.kinematics.infer import shipped_model
    from services.lab.validation import import_recording

    model = model or shipped_model()
    rng = np.random.default_rng(seed)
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for rec in recordings:
            if rec.kind == "control":
                continue
            try:
                session = import_recording(rec, Path(tmp))
                rows.append(score_windows(rec.name, rec.kind, session, window_s, model, rng))
            except (ValueError, OSError) as e:
                rows.append(WindowRow(rec.name, rec.kind, 0.0, error=f"{type(e).__name__}: {e}"))
    synth = WindowRow("synthetic clips", "synthetic", window_s)
    for k in range(synthetic):
        clip = synthetic_clip(SYNTHETIC_SEED + k, window_s)
        one = score_windows("clip", "synthetic", clip, window_s, model, rng, whole=False)
        for mode in MODES:
            synth.scores[mode] += one.scores[mode]
        synth.network_filled += one.network_filled
        synth.starts_s += one.starts_s
    return rows, synth


ACCEPTANCE_WINDOWS = {"speed_err_pct": (5.0, 8.0), "cadence_err_pct": (5.0, None)}
NETWORK_ONLY_LIMIT_PCT = 10.0
SECTION_BEGIN = "<!-- grip eval lab --window: begin -->"
SECTION_END = "<!-- grip eval lab --window: end -->"


def _f(v: float | None, digits: int = 1) -> str:
    return "—" if v is None or not math.isfinite(v) else f"{v:.{digits}f}"


def _cells(rows: list[WindowRow], mode: str) -> str:
    out = []
    for metric in METRICS:
        med, p90, n = pooled(rows, mode, metric)
        out.append(f"{_f(med)} / {_f(p90)} ({n})")
    return " | ".join(out)


def markdown_section(rows: list[WindowRow], synth: WindowRow, window_s: float,
                     model_version: str = "") -> str:
    """The docs/validation.md section of the window benchmark (between SECTION_BEGIN/END)."""
    real = [r for r in rows if not r.error]
    lab = [r for r in real if r.kind != "gaitmap"]
    head = ("| windows | mode | speed err % | cadence err % | stride length err % "
            "| path speed err % |")
    lines = [SECTION_BEGIN, "", f"## Short trials: {window_s:g} s windows, kinematic estimate",
             "", f"`grip eval lab --window {window_s:g}`"
             + (f", model `{model_version}`" if model_version else "") + ": every shared "
             f"recording cut into overlapping {window_s:g} s windows, each starting at a "
             "random (seeded) phase of the gait cycle and processed alone through the "
             "kinematic estimate (no physics), with the foot-odometry fusion (*fused*) and "
             "without it (*network*: KinematicsNet's own velocity); and "
             f"{SYNTHETIC_CLIPS} synthetic {window_s:g} s clips that start mid-stride. "
             "Cells: median / 90th percentile over windows (windows scored). Definitions: "
             "`services/lab/windows.py`.", "", head, "|---|---|---|---|---|---|"]
    for name, group in (("gait-lab recordings (pooled)", lab),
                        ("all shared recordings (pooled)", real), ("synthetic clips", [synth])):
        for mode in MODES:
            lines.append(f"| {name} | {mode} | {_cells(group, mode)} |")
    lines += ["", "Per recording (speed error, %: median / 90th percentile over windows; the "
              "whole recording processed at once):", "",
              "| recording | s | windows | fused windows | network windows | network fills % "
              "of the path (median) | whole: fused | whole: network |",
              "|---|---|---|---|---|---|---|---|"]
    for r in rows:
        if r.error:
            lines.append(f"| {r.name} | — | — | — | — | — | — | {r.error} |")
            continue
        cells = []
        for mode in MODES:
            med, p90, n = stats([s["speed_err_pct"] for s in r.scores[mode]])
            cells.append(f"{_f(med)} / {_f(p90)} ({n})")
        filled = stats([100.0 * x for x in r.network_filled if math.isfinite(x)])[0]
        whole = [_f(r.whole.get(m, {}).get("speed_err_pct")) for m in MODES]
        lines.append(f"| {r.name} | {r.duration_s:g} | {len(r.starts_s)} | {cells[0]} | "
                     f"{cells[1]} | {_f(filled)} | {whole[0]} | {whole[1]} |")
    lines += ["", "Acceptance (issue 17), on the gait-lab recordings' windows, fused: "
              + "; ".join(_acceptance(lab)) + ". Network-only walking speed on every whole "
              f"shared recording ≤ {NETWORK_ONLY_LIMIT_PCT:g} %: " + _network_check(real) + ".",
              "", SECTION_END]
    return "\n".join(lines)


def _acceptance(rows: list[WindowRow]) -> list[str]:
    out = []
    for metric, (lim_med, lim_p90) in ACCEPTANCE_WINDOWS.items():
        med, p90, _ = pooled(rows, "fused", metric)
        ok = med is not None and med <= lim_med and (lim_p90 is None or p90 <= lim_p90)
        lim = f"median ≤ {lim_med:g} %" + (f", p90 ≤ {lim_p90:g} %" if lim_p90 else "")
        out.append(f"{metric.removesuffix('_err_pct')} {lim}: {'pass' if ok else 'FAIL'}")
    return out


def _network_check(rows: list[WindowRow]) -> str:
    vals = {r.name: r.whole.get("network", {}).get("speed_err_pct") for r in rows}
    bad = [n for n, v in vals.items() if v is None or v > NETWORK_ONLY_LIMIT_PCT]
    return "pass" if not bad else "FAIL (" + ", ".join(bad) + ")"


def with_section(document: str, section: str) -> str:
    """document with its window-benchmark section replaced by `section` (appended if none)."""
    if SECTION_BEGIN in document and SECTION_END in document:
        a = document.index(SECTION_BEGIN)
        b = document.index(SECTION_END) + len(SECTION_END)
        return document[:a] + section + document[b:]
    return document.rstrip("\n") + "\n\n" + section + "\n"


def section_of(document: str) -> str:
    """The window-benchmark section of a document ('' if none)."""
    if SECTION_BEGIN in document and SECTION_END in document:
        a = document.index(SECTION_BEGIN)
        return document[a:document.index(SECTION_END) + len(SECTION_END)]
    return ""
