"""Load shipped KinematicsNet weights and run them on a session."""

from __future__ import annotations

from functools import lru_cache
from pathlib import Path

import numpy as np
import torch

from services.kinematics.features import KinematicEstimate, decode, session_features
from services.kinematics.fusion import fuse_odometry
from services.kinematics.model import (
    PREVIOUS,
    STAGE_DIMS,
    STAGES,
    KinematicsNet,
    stack_outputs,
)
from services.weights.checkpoint import load_network

DEFAULT_FILE = "kinematics.pt"


def load_model(path: Path) -> KinematicsNet:
    """A KinematicsNet in eval mode from a checkpoint written by `grip train kinematics`."""
    ck = load_network(path, "kinematics")
    model = KinematicsNet(**ck["config"])
    model.load_state_dict(ck["state_dict"])
    model.mask_insoles = bool(ck.get("mask_insoles", False))
    return model.eval()


@lru_cache(maxsize=4)
def shipped_model(name: str = DEFAULT_FILE) -> KinematicsNet:
    """The checkpoint shipped in the weights directory (loaded once per process)."""
    from services.settings import get_settings

    return load_model(get_settings().weights_dir / name)


CHUNK_FRAMES = 3600  # a minute at 60 Hz: what one call of the LSTMs holds in memory


@torch.no_grad()
def run_outputs(model: KinematicsNet, x: np.ndarray, chunk: int = CHUNK_FRAMES) -> np.ndarray:
    """Whole-sequence inference: features (T, F) → stacked outputs (T, D) float32.

    The LSTMs run `chunk` frames at a time with their states carried from one chunk to the
    next, which is the same recurrence as one call over the whole sequence; only one chunk's
    activations are held at a time."""
    if chunk < 1:
        raise ValueError(f"chunk={chunk} must be positive")
    T = x.shape[0]
    out = np.empty((T, sum(STAGE_DIMS.values())), dtype=np.float32)
    states: dict[str, tuple[torch.Tensor, torch.Tensor] | None] = dict.fromkeys(STAGES)
    for a in range(0, T, chunk):
        xn = model.normalize(torch.from_numpy(np.ascontiguousarray(x[a : a + chunk]))[None])
        outs: dict[str, torch.Tensor] = {}
        for name in STAGES:
            prev = PREVIOUS[name]
            inp = xn if prev is None else torch.cat([xn, outs[prev]], dim=-1)
            outs[name], states[name] = model.stages[name](inp, states[name])
        out[a : a + chunk] = stack_outputs(outs)[0].numpy()
    return out


def decode_chunked(out: np.ndarray, imu_ori: np.ndarray, height_m: float, fps: float,
                   chunk: int = CHUNK_FRAMES) -> KinematicEstimate:
    """`features.decode` a chunk at a time (it is per frame) into preallocated arrays, so
    its temporaries stay a chunk long."""
    T = out.shape[0]
    first = decode(out[:chunk], imu_ori[:chunk], height_m, fps)
    if chunk >= T:
        return first
    names = ("leaf_rel", "joint_rel", "global_quat", "local_quat", "key_vel")
    full = {n: np.empty((T, *getattr(first, n).shape[1:])) for n in names}
    for a in range(0, T, chunk):
        piece = first if a == 0 else decode(out[a : a + chunk], imu_ori[a : a + chunk],
                                            height_m, fps)
        for n in names:
            full[n][a : a + chunk] = getattr(piece, n)
    return KinematicEstimate(**full, fps=fps)


def estimate(session, model: KinematicsNet | None = None,
             odometry: bool = True) -> KinematicEstimate:
    """KinematicsNet's world-frame estimate for a session (already at 60 Hz); with `odometry`,
    its stride-mean horizontal velocities come from the foot IMUs' zero-velocity-updated
    odometry wherever that is reliable (services.kinematics.fusion; a model that masks the
    insoles gets odometry that does not use them either)."""
    model = model or shipped_model()
    masked = getattr(model, "mask_insoles", False)
    x = session_features(session, mask_insoles=masked)
    out = run_outputs(model, x)
    del x
    est = decode_chunked(out, session.imu_ori, session.meta.subject.height_m, session.fps)
    del out
    return fuse_odometry(est, session, use_insoles=not masked) if odometry else est
