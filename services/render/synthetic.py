"""A RESULT without the networks: procedural walking through forward kinematics, with the
vertical GRF shared between the feet in contact. What the render benchmark draws."""

from __future__ import annotations

import numpy as np

from services.motion.activities import Stand, Walk
from services.motion.gait_params import GaitParams, Subject
from services.motion.procedural import generate
from services.signals import GRAVITY


def walking_result(seconds: float = 10.0, *, height_m: float = 1.75, mass_kg: float = 70.0,
                   speed: float = 1.3, heading: float = 0.0,
                   recovered: tuple[float, float] | None = None, fps: float = 60.0
                   ) -> dict[str, np.ndarray]:
    """RESULT arrays of a subject standing 0.5 s, then walking straight for the rest of
    `seconds`; frames within `recovered` (start, end s) are flagged as fall recovery."""
    if not 0.5 <= seconds <= 3600.0:
        raise ValueError(f"seconds={seconds} outside 0.5–3600 s")
    steps = max(2, int(np.ceil(seconds * 2.2 * speed)))  # more than enough; trimmed below
    motion = generate([Stand(duration=0.5), Walk(steps=steps, gait=GaitParams(speed=speed))],
                      Subject(height_m, mass_kg), fps, heading=heading)
    T = int(round(seconds * fps))
    if motion.num_frames < T:
        raise ValueError(f"the walk lasted {motion.duration_s:.1f} s, less than {seconds} s")
    joint_pos, _ = motion.global_pose()
    contact = motion.contact[:T].astype(np.float32)
    grf = np.zeros((T, 2, 3), np.float32)
    share = contact / np.maximum(contact.sum(axis=1, keepdims=True), 1.0)
    grf[:, :, 2] = mass_kg * GRAVITY * share
    source = np.zeros(T, np.float32)
    if recovered is not None:
        t = np.arange(T) / fps
        source[(t >= recovered[0]) & (t < recovered[1])] = 1.0
    return {"fps": np.array(fps), "root_pos": motion.root_pos[:T].astype(np.float32),
            "joint_quat": motion.local_quat[:T].astype(np.float32),
            "joint_pos": joint_pos[:T].astype(np.float32), "contact": contact, "grf": grf,
            "torque": np.zeros((T, 23, 3), np.float32), "source": source,
            "subject_height_m": np.array(height_m), "subject_mass_kg": np.array(mass_kg)}
