"""Per-frame series of a run for plotting against time: sagittal joint angles, vertical GRF
(insoles as recorded vs simulated) and sagittal joint moments.

`frame_series(arrays, session)` takes the RESULT arrays (fps, joint_quat T×24×4 local;
optionally grf T×2×3, torque T×23×3, source T, subject_mass_kg) and the run's session (for
the insoles' vGRF) and returns JSON-able lists, one value per result frame. Angles and moments
come from `clinical_angles` (the conventions of the gait report); nothing is recomputed here.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np

from services.analysis import clinical_angles as ca
from services.signals import GRAVITY

# the sagittal component of each joint (index in ANGLE_COMPONENTS / MOMENT_COMPONENTS)
SAGITTAL = 0
DECIMALS = 3


def _rounded(x: np.ndarray) -> list[float | None]:
    """Values as a list, NaN and infinities as None (JSON has no NaN)."""
    x = np.round(np.asarray(x, dtype=np.float64), DECIMALS)
    return [None if not np.isfinite(v) else float(v) for v in x]


def _sides(per_side: Mapping[str, np.ndarray]) -> dict[str, list[float | None]]:
    return {side: _rounded(per_side[side][:, SAGITTAL]) for side in ca.SIDES}


def insole_vgrf(session: Any, fps: float, num_frames: int) -> np.ndarray:
    """The session's insole vGRF (N), left and right, at the result's frame times
    (frame k at k / fps from the session's first sample): (num_frames, 2)."""
    t = np.asarray(session.time, dtype=np.float64)
    grf = np.asarray(session.insole_grf, dtype=np.float64)
    if grf.shape != (t.shape[0], 2):
        raise ValueError(f"insole_grf has shape {grf.shape}; expected ({t.shape[0]}, 2)")
    frame_t = t[0] + np.arange(num_frames) / fps
    return np.stack([np.interp(frame_t, t, grf[:, s]) for s in range(2)], axis=1)


def frame_series(arrays: Mapping[str, Any], session: Any = None) -> dict[str, Any]:
    """The per-frame series of a run (see the module doc); JSON-able.

    Keys: fps, num_frames, time_s, angles_deg {hip|knee|ankle: {left, right}} (hip and knee
    flexion +, ankle dorsiflexion +), vgrf_n {insole, simulated: {left, right} | None},
    body_weight_n, moments_nm_per_kg {hip|knee|ankle: {left, right}} | None (hip and knee
    extensor +, ankle plantarflexor +), recovered (1 where the frame came from fall recovery),
    conventions.
    """
    for key in ("fps", "joint_quat"):
        if key not in arrays:
            raise ValueError(f"the result has no {key!r} array")
    fps = float(np.asarray(arrays["fps"]).reshape(-1)[0])
    if not fps > 0:
        raise ValueError(f"fps={fps} must be positive")
    local = np.asarray(arrays["joint_quat"], dtype=np.float64)
    T = local.shape[0]
    angles = ca.joint_angles(local)
    mass = (float(np.asarray(arrays["subject_mass_kg"]).reshape(-1)[0])
            if "subject_mass_kg" in arrays else None)
    if mass is None and session is not None:
        mass = float(session.meta.subject.mass_kg)
    vgrf: dict[str, Any] = {"insole": None, "simulated": None}
    if session is not None:
        ins = insole_vgrf(session, fps, T)
        vgrf["insole"] = {side: _rounded(ins[:, s]) for s, side in enumerate(ca.SIDES)}
    if "grf" in arrays:
        sim = np.asarray(arrays["grf"], dtype=np.float64)
        if sim.shape != (T, 2, 3):
            raise ValueError(f"grf has shape {sim.shape}; expected ({T}, 2, 3)")
        vgrf["simulated"] = {side: _rounded(sim[:, s, 2]) for s, side in enumerate(ca.SIDES)}
    moments = None
    if "torque" in arrays and mass is not None and mass > 0:
        m = ca.joint_moments(np.asarray(arrays["torque"], dtype=np.float64), local, mass)
        moments = {joint: _sides(m[joint]) for joint in ca.JOINTS}
    source = (np.asarray(arrays["source"], dtype=np.float64).reshape(T) if "source" in arrays
              else np.zeros(T))
    return {
        "fps": fps,
        "num_frames": T,
        "time_s": _rounded(np.arange(T) / fps),
        "angles_deg": {joint: _sides(angles[joint]) for joint in ca.JOINTS},
        "vgrf_n": vgrf,
        "body_weight_n": None if mass is None else round(mass * GRAVITY, 3),
        "moments_nm_per_kg": moments,
        "recovered": [int(v > 0.5) for v in source],
        "conventions": {k: ca.CONVENTIONS[k] for k in ("hip", "knee", "ankle", "moments")},
    }
