"""Rollout speed of DynamicsNet on one core (a benchmark: it measures and prints)."""

from __future__ import annotations

import time

import numpy as np
import torch

from services.dynamics.reference import Reference
from services.dynamics.rollout import DynamicsNet, rollout


def bench(net: DynamicsNet, kinematics, seconds: float = 10.0, seed: int = 4242,
          repeats: int = 5) -> dict[str, float]:
    """Real-time factor (simulated seconds per second) of a whole-session rollout, by wall
    clock and by the process's CPU time (on a shared machine the CPU time is the steadier
    figure): the medians of `repeats` rollouts after one untimed warm-up (the first in a
    process runs ~10 % slower)."""
    from services.kinematics.infer import estimate
    from services.motion.procedural import generate_motion
    from services.sensors.noise import NoiseModel
    from services.sensors.synth import motion_to_session

    torch.set_num_threads(1)
    rng = np.random.default_rng(seed)
    session = motion_to_session(generate_motion(seed, seconds), NoiseModel(), rng)
    ref = Reference.from_estimate(estimate(session, kinematics), session, with_truth=False)
    rollout(ref, net)
    walls, cpus, qp = [], [], []
    for _ in range(repeats):
        t, c = time.perf_counter(), time.process_time()
        out = rollout(ref, net)
        walls.append(time.perf_counter() - t)
        cpus.append(time.process_time() - c)
        qp.append(float(out.get("qp_control_s", 0.0)))
    k = int(np.argsort(walls)[len(walls) // 2])
    wall = walls[k]
    cpu = float(np.median(cpus))
    return {"seconds": seconds, "wall_s": wall, "realtime_factor": seconds / wall,
            "frames_per_s": ref.num_frames / wall, "qp_share": qp[k] / wall, "cpu_s": cpu,
            "cpu_realtime_factor": seconds / cpu}
