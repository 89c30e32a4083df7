"""Accuracy of KinematicsNet on held-out sessions with truth (the `grip eval kinematics` keys)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from services.analysis.metrics import drift_m
from services.body import rotations as rot
from services.body.skeleton import KEY_JOINTS, LEAF_JOINTS, Skeleton
from services.kinematics.features import velocities
from services.kinematics.infer import estimate
from services.kinematics.model import KinematicsNet

DRIFT_SECONDS = 10.0


def score_session(session, model: KinematicsNet) -> dict[str, float]:
    """Per-session errors: means over frames and joints; drift after 10 s (NaN if shorter)."""
    tr = session.truth
    est = estimate(session, model)
    skel = Skeleton(session.meta.subject.height_m)
    pos = tr["truth_joint_pos"]
    _, glob = skel.fk(rot.quat_normalize(tr["truth_joint_quat"]), tr["truth_root_pos"])
    rel = pos - pos[:, :1]
    lp = np.linalg.norm(est.leaf_rel - rel[:, list(LEAF_JOINTS)], axis=-1).mean()
    fp = np.linalg.norm(est.joint_rel[:, 1:] - rel[:, 1:], axis=-1).mean()
    rot_err = np.degrees(rot.quat_geodesic(est.global_quat, glob)).mean()
    vel = velocities(pos[:, list(KEY_JOINTS)], session.fps)
    kv = np.linalg.norm(est.key_vel - vel, axis=-1).mean()
    root = est.integrated_root(tr["truth_root_pos"][0])
    drift = drift_m(root, tr["truth_root_pos"], int(round(DRIFT_SECONDS * session.fps)))
    return {"lp_mpjpe_mm": 1000 * lp, "fp_mpjpe_mm": 1000 * fp, "mpjre_deg": rot_err,
            "kv_err_mps": kv, "drift_10s_m": drift, "frames": float(pos.shape[0])}


def evaluate(files: list[Path], model: KinematicsNet) -> dict[str, float]:
    """Frame-weighted means over sessions; drift averaged over sessions ≥ 10 s."""
    from services.sensors.format import read_session

    rows = [score_session(read_session(f), model) for f in files]
    if not rows:
        raise ValueError("no session files to evaluate")
    w = np.array([r["frames"] for r in rows])
    out = {k: float(np.average([r[k] for r in rows], weights=w))
           for k in ("lp_mpjpe_mm", "fp_mpjpe_mm", "mpjre_deg", "kv_err_mps")}
    drifts = [r["drift_10s_m"] for r in rows if np.isfinite(r["drift_10s_m"])]
    out["drift_10s_m"] = float(np.mean(drifts)) if drifts else float("nan")
    out["sequences"] = len(rows)
    out["frames"] = int(w.sum())
    return out
