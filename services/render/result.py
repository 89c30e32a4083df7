"""What the preview draws, taken from a RESULT (the arrays `grip process` writes), checked, and
the frames a video of a given length shows."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from services.body.skeleton import NUM_JOINTS, PARENTS, REST_OFFSETS, TEMPLATE_HEIGHT_M
from services.result import REQUIRED
from services.signals import GRAVITY


@dataclass(frozen=True)
class RenderInput:
    """Per-frame arrays at the result's rate (T frames).

    joint_pos (T, 24, 3) global m; joint_quat (T, 24, 4) local w,x,y,z (the root's global);
    grf (T, 2, 3) N per foot; contact (T, 2) 0/1; source (T,) 0 simulated, 1 recovered.
    """

    fps: float
    joint_pos: np.ndarray
    joint_quat: np.ndarray
    grf: np.ndarray
    contact: np.ndarray
    source: np.ndarray
    height_m: float
    mass_kg: float

    @property
    def num_frames(self) -> int:
        return int(self.joint_pos.shape[0])

    @property
    def duration_s(self) -> float:
        return self.num_frames / self.fps

    @property
    def body_weight_n(self) -> float:
        return self.mass_kg * GRAVITY

    def frame_indices(self, seconds: float | None, out_fps: float) -> np.ndarray:
        """Result frames shown by a video of `out_fps` covering the first `seconds` (None: the
        whole session): the nearest earlier result frame for each video frame."""
        span = self.duration_s if seconds is None else min(float(seconds), self.duration_s)
        count = max(1, int(math.floor(span * out_fps + 1e-6)))
        idx = np.floor(np.arange(count) * (self.fps / out_fps) + 1e-6).astype(np.int64)
        return np.minimum(idx, self.num_frames - 1)


def _array(arrays: dict[str, Any], name: str, shape: tuple[int | None, ...]) -> np.ndarray:
    if name not in arrays:
        raise ValueError(f"the result lacks the array {name!r}")
    a = np.asarray(arrays[name])
    if a.ndim != len(shape) or any(s is not None and a.shape[i] != s
                                   for i, s in enumerate(shape)):
        want = "×".join("T" if s is None else str(s) for s in shape)
        raise ValueError(f"{name} has shape {a.shape}; expected {want}")
    if not np.issubdtype(a.dtype, np.number):
        raise ValueError(f"{name} has dtype {a.dtype}; expected numbers")
    a = a.astype(np.float64)
    if not np.isfinite(a).all():
        bad = np.flatnonzero(~np.isfinite(a.reshape(a.shape[0], -1)).all(axis=1))
        raise ValueError(f"{name} has non-finite values in {bad.size} frame(s), first {bad[0]}")
    return a


def _scalar(arrays: dict[str, Any], name: str) -> float | None:
    if name not in arrays:
        return None
    v = np.ravel(np.asarray(arrays[name], dtype=np.float64))
    if v.size != 1 or not np.isfinite(v[0]):
        raise ValueError(f"{name} must be one finite number")
    return float(v[0])


def height_from_bones(joint_pos: np.ndarray) -> float:
    """Standing height implied by the skeleton's bone lengths (median over frames)."""
    bones = np.linalg.norm(joint_pos[:, 1:] - joint_pos[:, list(PARENTS[1:])], axis=-1)
    template = np.linalg.norm(REST_OFFSETS[1:], axis=-1)
    return float(TEMPLATE_HEIGHT_M * np.median(bones, axis=0).sum() / template.sum())


def render_input(arrays: dict[str, Any]) -> RenderInput:
    """The arrays of a RESULT, checked; raises ValueError naming what is wrong.

    grf, contact and source are optional (a kinematics-only result): no arrows, no contact,
    all frames simulated. Height and mass come from subject_height_m / subject_mass_kg, else
    from the bone lengths and a 70 kg default (arrows are scaled by body weight).
    """
    missing = [k for k in REQUIRED if k not in arrays]
    if missing:
        raise ValueError("the result lacks the arrays " + ", ".join(missing)
                         + " (write it with `grip process`)")
    fps = _scalar(arrays, "fps")
    if fps is None or not 1.0 <= fps <= 1000.0:
        raise ValueError(f"fps={fps} outside 1–1000 Hz")
    joint_pos = _array(arrays, "joint_pos", (None, NUM_JOINTS, 3))
    T = joint_pos.shape[0]
    if T < 1:
        raise ValueError("the result has no frames")
    joint_quat = _array(arrays, "joint_quat", (T, NUM_JOINTS, 4))
    norms = np.linalg.norm(joint_quat, axis=-1)
    if (np.abs(norms - 1.0) > 1e-2).any():
        raise ValueError("joint_quat holds quaternions that are not unit length "
                         f"(norms {norms.min():.3f}–{norms.max():.3f})")
    grf = _array(arrays, "grf", (T, 2, 3)) if "grf" in arrays else np.zeros((T, 2, 3))
    contact = (_array(arrays, "contact", (T, 2)) if "contact" in arrays
               else np.zeros((T, 2)))
    source = _array(arrays, "source", (T,)) if "source" in arrays else np.zeros(T)
    height = _scalar(arrays, "subject_height_m") or height_from_bones(joint_pos)
    if not 0.5 <= height <= 3.0:
        raise ValueError(f"subject height {height:.2f} m is not plausible")
    mass = _scalar(arrays, "subject_mass_kg") or 70.0
    if not 10.0 <= mass <= 400.0:
        raise ValueError(f"subject_mass_kg={mass:.1f} is not plausible")
    return RenderInput(fps=fps, joint_pos=joint_pos, joint_quat=joint_quat / norms[..., None],
                       grf=grf, contact=contact > 0.5, source=source > 0.5, height_m=height,
                       mass_kg=mass)
