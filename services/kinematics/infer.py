"""Load shipped KinematicsNet weights and run them on a session."""

from __future__ import annotations

from functools import lru_cache
from pathlib import Path

import numpy as np
import torch

from services.kinematics.features import KinematicEstimate, decode, session_features
from services.kinematics.fusion import fuse_odometry
from services.kinematics.model import KinematicsNet, stack_outputs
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


@torch.no_grad()
def run_outputs(model: KinematicsNet, x: np.ndarray) -> np.ndarray:
    """Whole-sequence inference: features (T, F) → stacked outputs (T, D)."""
    return stack_outputs(model(torch.from_numpy(x)[None]))[0].numpy()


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
    est = decode(out, session.imu_ori, session.meta.subject.height_m, session.fps)
    return fuse_odometry(est, session, use_insoles=not masked) if odometry else est
