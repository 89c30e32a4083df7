"""Inference speed of KinematicsNet on one core (a benchmark: it measures and prints)."""

from __future__ import annotations

import time

import numpy as np
import torch

from services.kinematics.features import NUM_INPUTS
from services.kinematics.infer import run_outputs
from services.kinematics.model import KinematicsNet
from services.kinematics.streaming import KinematicsStream


def bench(model: KinematicsNet, seconds: float = 60.0, fps: float = 60.0,
          repeats: int = 3) -> dict[str, float]:
    """Frames/s for whole-sequence and for frame-by-frame inference, one thread."""
    torch.set_num_threads(1)
    n = int(seconds * fps)
    x = np.random.default_rng(0).normal(size=(n, NUM_INPUTS)).astype(np.float32)
    run_outputs(model, x[:120])
    whole = []
    for _ in range(repeats):
        t = time.perf_counter()
        run_outputs(model, x)
        whole.append(n / (time.perf_counter() - t))
    stream = KinematicsStream(model)
    m = min(n, 1200)
    live = []
    for _ in range(repeats):
        stream.reset()
        t = time.perf_counter()
        for i in range(m):
            stream.step(x[i])
        live.append(m / (time.perf_counter() - t))
    return {"whole_sequence_fps": float(np.median(whole)),
            "frame_by_frame_fps": float(np.median(live)), "frames": n}
