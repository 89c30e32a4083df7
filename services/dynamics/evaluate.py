"""`grip eval dynamics`: the rows of the DynamicsNet evaluation on unseen sessions.

(a) kinematic baseline: KinematicsNet with integrated root velocity, no physics;
(b) PD tracking of the estimate with zero residual, plus fall recovery; (b′, key "q") the
whole-body QP base (wbc.py) alone with zero residual, plus fall recovery;
(o) the QP base on the session's true kinematics (an oracle estimate; the insoles as
recorded): what the controller does when the estimate is perfect, which separates the
controller's own falls and errors from the estimate's;
(c) the shipped policy, DynamicsNet's residual on the QP base (dynamics_qp.pt), plus fall
recovery; (d) (c) without insoles (KinematicsNet trained without them, the policy's insole
inputs zeroed, and the recovery without insole signals: `Reference.has_insoles`).
Predictions are aligned to the truth in xy at the first frame.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from services.analysis import metrics as m
from services.body import rotations as rot
from services.body.skeleton import FOOT_JOINTS, Skeleton
from services.dynamics.reference import Reference, perfect_estimate
from services.dynamics.rollout import DynamicsNet, rollout
from services.motion.soles import sole_world

ROWS = {"a": "kinematic baseline (integrated velocity)",
        "b": "PD tracking, zero residual + recovery",
        "q": "whole-body QP base alone, zero residual + recovery",
        "o": "QP base on the true kinematics (oracle estimate)",
        "c": "QP base + DynamicsNet residual + recovery",
        "d": "QP base + DynamicsNet residual + recovery, insoles masked"}
COLUMNS = ("g_mpjpe_mm", "pa_mpjpe_mm", "mpjre_deg", "foot_penetration_mm",
           "foot_sliding_mm", "jitter", "vgrf_err_pct_bw", "drift_10s_m", "frames_simulated_pct",
           "sequences_without_fall_pct", "qp_fallbacks_per_1000")
# row q is printed as (b′): it sits between (b) and (c)
LABELS = {"q": "b′", "o": "b′ oracle"}
DRIFT_FRAME = 600


@dataclass
class Models:
    kinematics: object
    kinematics_masked: object | None
    dynamics: DynamicsNet
    pd_only: DynamicsNet
    qp_base: DynamicsNet | None = None


def score(result: dict[str, np.ndarray], session) -> dict[str, float]:
    """All columns for one predicted result (RESULT arrays) against the session's truth."""
    tr = session.truth
    skel = Skeleton(session.meta.subject.height_m)
    fps = session.fps
    off = m.align_xy(result["root_pos"], tr["truth_root_pos"])
    root = result["root_pos"] + off
    pos, glob = skel.fk(rot.quat_normalize(result["joint_quat"].astype(np.float64)), root)
    tpos = tr["truth_joint_pos"]
    _, tglob = skel.fk(rot.quat_normalize(tr["truth_joint_quat"]), tr["truth_root_pos"])
    soles = sole_world(skel, pos, glob)
    src = result.get("source", np.zeros(root.shape[0]))
    row = {
        "g_mpjpe_mm": m.mpjpe_mm(pos, tpos),
        "pa_mpjpe_mm": m.pa_mpjpe_mm(pos, tpos),
        "mpjre_deg": m.mpjre_deg(glob, tglob),
        "foot_penetration_mm": m.foot_penetration_mm(soles),
        "foot_sliding_mm": m.foot_sliding_mm(soles, pos[:, list(FOOT_JOINTS)],
                                              tr["truth_contact"]),
        "jitter": m.jitter(pos, fps),
        "vgrf_err_pct_bw": (m.vgrf_error_pct_bw(result["grf"][..., 2], tr["truth_grf"],
                                                session.meta.subject.mass_kg, fps)
                            if "grf" in result else float("nan")),
        "drift_10s_m": m.drift_m(root, tr["truth_root_pos"], DRIFT_FRAME),
        "frames_simulated_pct": 100.0 * float((src == 0).mean()) if "grf" in result
        else float("nan"),
        "sequences_without_fall_pct": (100.0 * float(not src.any())) if "grf" in result
        else float("nan"),
        "qp_fallbacks_per_1000": float(result.get("qp_fallbacks_per_1000", float("nan"))),
    }
    return row


def kinematic_baseline(est, session) -> dict[str, np.ndarray]:
    """Row (a): the estimate's local pose on its integrated root velocity."""
    skel = Skeleton(session.meta.subject.height_m)
    start = session.truth["truth_root_pos"][0]
    return {"root_pos": est.integrated_root(start), "joint_quat": est.local_quat,
            "joint_pos": skel.fk(est.local_quat, est.integrated_root(start))[0]}


def oracle_reference(session, name: str = "") -> Reference:
    """The session's reference with its true kinematics as the estimate."""
    tr = session.truth
    if tr is None or "truth_joint_quat" not in tr:
        raise ValueError(f"{name or 'session'}: row (o) needs the session's truth_* arrays")
    est = perfect_estimate(tr["truth_root_pos"], tr["truth_joint_quat"],
                           session.meta.subject.height_m, session.fps)
    return Reference.from_estimate(est, session, with_truth=False, name=name)


def evaluate_session(path: Path, models: Models, rows: str = "abcd") -> dict[str, dict]:
    from services.kinematics.infer import estimate
    from services.sensors.format import read_session

    s = read_session(path)
    est = estimate(s, models.kinematics)
    out: dict[str, dict] = {}
    ref = Reference.from_estimate(est, s, with_truth=False, name=path.name)
    if "a" in rows:
        out["a"] = score(kinematic_baseline(est, s), s)
    if "b" in rows:
        out["b"] = score(rollout(ref, models.pd_only), s)
    if "q" in rows and models.qp_base is not None:
        out["q"] = score(rollout(ref, models.qp_base), s)
    if "o" in rows and models.qp_base is not None:
        out["o"] = score(rollout(oracle_reference(s, path.name), models.qp_base), s)
    if "c" in rows:
        out["c"] = score(rollout(ref, models.dynamics), s)
    if "d" in rows and models.kinematics_masked is not None:
        est_m = estimate(s, models.kinematics_masked)
        ref_m = Reference.from_estimate(est_m, s, with_truth=False, mask_insoles=True,
                                        name=path.name)
        out["d"] = score(rollout(ref_m, models.dynamics), s)
    return out


def evaluate(files: list[Path], models: Models, rows: str = "abcd", workers: int = 2
             ) -> dict[str, dict[str, float]]:
    """Means over sequences of every column, per row (drift over sequences ≥ 10 s)."""
    import multiprocessing as mp
    from concurrent.futures import ProcessPoolExecutor

    if not files:
        raise ValueError("no session files to evaluate")
    if workers > 1:
        # forkserver: a child forked from a process whose torch thread pools are running
        # deadlocks in its first torch call
        with ProcessPoolExecutor(workers, mp_context=mp.get_context("forkserver")) as pool:
            per = list(pool.map(evaluate_session, files, [models] * len(files),
                                [rows] * len(files)))
    else:
        per = [evaluate_session(f, models, rows) for f in files]
    table: dict[str, dict[str, float]] = {}
    for r in rows:
        vals = [p[r] for p in per if r in p]
        if not vals:
            continue
        table[r] = {c: float(np.nanmean([v[c] for v in vals]))
                    if any(np.isfinite(v[c]) for v in vals) else float("nan") for c in COLUMNS}
        table[r]["sequences"] = len(vals)
    return table


def markdown(table: dict[str, dict[str, float]]) -> str:
    """The evaluation table as Markdown."""
    head = "| row | " + " | ".join(COLUMNS) + " |"
    sep = "|---|" + "---:|" * len(COLUMNS)
    lines = [head, sep]
    for r, vals in table.items():
        cells = ["—" if not np.isfinite(vals[c]) else f"{vals[c]:.2f}" for c in COLUMNS]
        lines.append(f"| ({LABELS.get(r, r)}) {ROWS[r]} | " + " | ".join(cells) + " |")
    return "\n".join(lines)
