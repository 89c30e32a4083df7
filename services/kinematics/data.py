"""Training data for KinematicsNet: session files with truth → features and targets."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from services.body.skeleton import Skeleton
from services.kinematics.features import session_features, targets_from_truth


@dataclass
class Sequence:
    """One session's network input x (T, F), stacked targets y (T, D) and skeleton scale."""

    name: str
    x: np.ndarray
    y: np.ndarray
    scale: float


def load_sequence(path: Path, mask_insoles: bool = False) -> Sequence:
    """Features and targets from a synthetic (or lab-imported) session carrying truth_*."""
    from services.body.rotations import quat_normalize
    from services.sensors.format import read_session

    s = read_session(path)
    for key in ("truth_joint_pos", "truth_joint_quat"):
        if key not in s.truth:
            raise ValueError(f"{path}: {key} missing; training needs sessions with truth arrays")
    height = s.meta.subject.height_m
    skel = Skeleton(height)
    _, glob = skel.fk(quat_normalize(s.truth["truth_joint_quat"]), s.truth["truth_root_pos"])
    t = targets_from_truth(s.truth["truth_joint_pos"], glob, s.imu_ori, height, s.fps)
    x = session_features(s, mask_insoles=mask_insoles)
    return Sequence(name=path.name, x=x, y=t.stacked(), scale=skel.scale)


def load_dir(data: Path, mask_insoles: bool = False, limit: int | None = None
             ) -> list[Sequence]:
    """All session files of a directory, sorted by name."""
    files = sorted(data.glob("*.npz"))[:limit]
    if not files:
        raise FileNotFoundError(f"no .npz session files in {data}")
    return [load_sequence(f, mask_insoles) for f in files]


class WindowSampler:
    """Random fixed-length windows over a set of sequences, weighted by length."""

    def __init__(self, seqs: list[Sequence], length: int, rng: np.random.Generator) -> None:
        self.seqs = [s for s in seqs if s.x.shape[0] >= length]
        if not self.seqs:
            raise ValueError(f"no sequence is at least {length} frames long")
        self.length = length
        self.rng = rng
        lens = np.array([s.x.shape[0] - length + 1 for s in self.seqs], dtype=np.float64)
        self.p = lens / lens.sum()
        self.frames = int(sum(s.x.shape[0] for s in self.seqs))

    def batch(self, size: int) -> tuple[np.ndarray, np.ndarray]:
        idx = self.rng.choice(len(self.seqs), size=size, p=self.p)
        xs, ys = [], []
        for i in idx:
            s = self.seqs[i]
            a = int(self.rng.integers(0, s.x.shape[0] - self.length + 1))
            xs.append(s.x[a:a + self.length])
            ys.append(s.y[a:a + self.length])
        return np.stack(xs), np.stack(ys)
