"""Load shipped KinematicsNet weights and run them on a session."""

from __future__ import annotations

import tempfile
from dataclasses import dataclass, replace
from functools import lru_cache
from pathlib import Path

import numpy as np
import torch

from services.body.skeleton import FOOT_JOINTS, KEY_JOINTS
from services.kinematics.features import KinematicEstimate, decode, session_features
from services.kinematics.fusion import fused_velocities
from services.kinematics.model import (
    STAGE_DIMS,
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


class FrameSpill:
    """Frames (T, D) float32 in an anonymous temporary file, written and read a stretch at a
    time by slicing. Reads are plain file reads, not a memory map: the pages stay the file
    cache's, outside the process's resident memory."""

    def __init__(self, num_frames: int, width: int) -> None:
        self.shape = (num_frames, width)
        self.dtype = np.dtype(np.float32)
        self._file = tempfile.TemporaryFile()  # noqa: SIM115 (removed when it is collected)
        self._file.truncate(num_frames * width * self.dtype.itemsize)

    def _rows(self, k: slice) -> range:
        rows = range(*k.indices(self.shape[0]))
        if rows.step != 1:
            raise ValueError(f"frames={k} must be a slice with step 1")
        return rows

    def __setitem__(self, k: slice, value: np.ndarray) -> None:
        rows = self._rows(k)
        data = np.ascontiguousarray(value, dtype=self.dtype)
        if data.shape != (len(rows), self.shape[1]):
            raise ValueError(f"{data.shape} rows for frames {k} of {self.shape}")
        self._file.seek(rows.start * self.shape[1] * self.dtype.itemsize)
        self._file.write(data.tobytes())

    def __getitem__(self, k: slice) -> np.ndarray:
        rows = self._rows(k)
        self._file.seek(rows.start * self.shape[1] * self.dtype.itemsize)
        data = np.fromfile(self._file, self.dtype, count=len(rows) * self.shape[1])
        return data.reshape(len(rows), self.shape[1])


@torch.no_grad()
def run_outputs(model: KinematicsNet, x: np.ndarray, chunk: int = CHUNK_FRAMES,
                out: np.ndarray | FrameSpill | None = None) -> np.ndarray | FrameSpill:
    """Whole-sequence inference: features (T, F) → stacked outputs (T, D) float32, into
    `out` when given (an array or a FrameSpill of that shape).

    The LSTMs run `chunk` frames at a time with their states carried from one chunk to the
    next, which is the same recurrence as one call over the whole sequence; only one chunk's
    activations are held at a time."""
    if chunk < 1:
        raise ValueError(f"chunk={chunk} must be positive")
    T = x.shape[0]
    if out is None:
        out = np.empty((T, sum(STAGE_DIMS.values())), dtype=np.float32)
    states = None
    for a in range(0, T, chunk):
        outs, states = model.forward_from(
            torch.from_numpy(np.ascontiguousarray(x[a : a + chunk]))[None], states)
        out[a : a + chunk] = stack_outputs(outs)[0].numpy()
    return out


@dataclass(frozen=True)
class StreamedEstimate:
    """KinematicsNet's estimate of a session held compactly: the network's float32 outputs
    (T, D), decoded a stretch at a time by `frames`, and the key-joint velocities (T, 6, 3),
    fused with the foot odometry over the whole session (`fusion.fused_velocities`). The
    outputs may be a FrameSpill (on disk)."""

    outputs: np.ndarray | FrameSpill
    imu_ori: np.ndarray  # the session's (T, 4, 4), which the decoding's heading frame needs
    height_m: float
    fps: float
    key_vel: np.ndarray
    network_filled: float | None = None
    notes: tuple[str, ...] = ()

    @property
    def num_frames(self) -> int:
        return int(self.outputs.shape[0])

    def frames(self, k: slice) -> KinematicEstimate:
        """The estimate of frames k (what `estimate` gives for them)."""
        est = decode(self.outputs[k], self.imu_ori[k], self.height_m, self.fps)
        return replace(est, key_vel=self.key_vel[k], network_filled=self.network_filled,
                       notes=self.notes)


def estimate_stream(session, model: KinematicsNet | None = None, odometry: bool = True,
                    spill: bool = False) -> StreamedEstimate:
    """`estimate`, held as a StreamedEstimate (its float64 arrays are never made whole); with
    `spill`, the network's outputs are kept in a temporary file (FrameSpill)."""
    model = model or shipped_model()
    masked = getattr(model, "mask_insoles", False)
    T, height, fps = session.num_frames, session.meta.subject.height_m, float(session.fps)
    width = sum(STAGE_DIMS.values())
    out = run_outputs(model, session_features(session, masked, chunk=CHUNK_FRAMES),
                      out=FrameSpill(T, width) if spill else None)
    kv = np.empty((T, len(KEY_JOINTS), 3))
    ankles = np.empty((T, 2, 3))
    for a in range(0, T, CHUNK_FRAMES):
        k = slice(a, a + CHUNK_FRAMES)
        est = decode(out[k], session.imu_ori[k], height, fps)
        kv[k], ankles[k] = est.key_vel, est.joint_rel[:, list(FOOT_JOINTS)]
    share, notes = None, ()
    if odometry:
        kv, share, notes = fused_velocities(kv, ankles, fps, session, use_insoles=not masked)
    return StreamedEstimate(out, session.imu_ori, height, fps, kv, share, notes)


def estimate(session, model: KinematicsNet | None = None,
             odometry: bool = True) -> KinematicEstimate:
    """KinematicsNet's world-frame estimate for a session (already at 60 Hz); with `odometry`,
    its stride-mean horizontal velocities come from the foot IMUs' zero-velocity-updated
    odometry wherever that is reliable (services.kinematics.fusion; a model that masks the
    insoles gets odometry that does not use them either)."""
    return estimate_stream(session, model, odometry).frames(slice(None))
