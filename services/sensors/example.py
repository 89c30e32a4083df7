"""A valid format-v1 session built in memory: a subject standing still in the rest pose.

Useful as test fixture and as a worked example of the format: every sensor segment is as in
the rest pose (identity orientation), free acceleration is zero, each foot carries half the
body weight with its centre of pressure a few centimetres ahead of the ankle, both in contact.
"""

from __future__ import annotations

import numpy as np

from services.body import rotations as rot
from services.sensors.format import Session
from services.sensors.schema import INSOLE_NAMES, SENSOR_NAMES, SessionMeta, Subject
from services.signals import GRAVITY

STANDING_COP_X_M = 0.04  # quiet stance: CoP a little ahead of the ankle joint


def standing_session(
    seconds: float = 3.0, fps: float = 60.0, *, height_m: float = 1.75, mass_kg: float = 70.0
) -> Session:
    """`seconds` of quiet standing at `fps` Hz for a subject of the given height and mass."""
    if not seconds > 0 or not fps > 0:
        raise ValueError(f"seconds={seconds} and fps={fps} must be positive")
    T = int(round(seconds * fps))
    if T < 2:
        raise ValueError(f"{seconds} s at {fps} Hz gives {T} frame(s); need at least 2")
    cop = np.zeros((T, 2, 2))
    cop[..., 0] = STANDING_COP_X_M
    meta = SessionMeta(
        subject=Subject(height_m=height_m, mass_kg=mass_kg),
        sample_rate_hz=fps,
        devices={name: {"model": "synthetic"} for name in SENSOR_NAMES + INSOLE_NAMES},
        notes="synthetic quiet standing (services.sensors.example)",
    )
    return Session(
        time=np.arange(T) / fps,
        imu_ori=rot.identity_quat((T, len(SENSOR_NAMES))),
        imu_acc=np.zeros((T, len(SENSOR_NAMES), 3)),
        insole_grf=np.full((T, 2), 0.5 * mass_kg * GRAVITY),
        insole_cop=cop,
        insole_contact=np.ones((T, 2)),
        meta=meta,
    )
