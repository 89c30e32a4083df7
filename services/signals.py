"""The ground floor: signal helpers every stage shares. Imports nothing from the project.

GRAVITY is the magnitude of the world's gravity (acting along −z, DESIGN §2). `contact_runs`
turns a contact flag into (first, last) runs; `second_difference` is the ±n-frame acceleration
the synthetic data and the lab import use (sparse-IMU practice); `lowpass` is the 7 Hz
Butterworth of the paper's GRF metric and of the lab import's marker smoothing.
"""

from __future__ import annotations

import numpy as np
from scipy.signal import butter, filtfilt

GRAVITY = 9.81  # m/s², acting along −z
ACC_STRIDE_60HZ = 4  # ±4 frames at 60 Hz (≈67 ms); scaled with the frame rate

__all__ = ["ACC_STRIDE_60HZ", "GRAVITY", "acc_stride", "contact_runs", "lowpass",
           "second_difference"]


def contact_runs(contact: np.ndarray) -> list[tuple[int, int]]:
    """(first, last) frame of each run of True in a 1-D boolean array."""
    c = np.asarray(contact, dtype=bool).astype(np.int8)
    edges = np.diff(np.concatenate([[0], c, [0]]))
    starts = np.flatnonzero(edges == 1)
    ends = np.flatnonzero(edges == -1) - 1
    return list(zip(starts.tolist(), ends.tolist(), strict=True))


def acc_stride(fps: float) -> int:
    """Frames either side in the acceleration second difference: 4 at 60 Hz, scaled."""
    if not fps > 0:
        raise ValueError(f"fps={fps} must be positive")
    return max(1, round(ACC_STRIDE_60HZ * fps / 60.0))


def second_difference(x: np.ndarray, fps: float, stride: int | None = None) -> np.ndarray:
    """Second derivative along axis 0 by a = (x[t-n] + x[t+n] - 2 x[t]) / (n dt)².

    n = `stride` (default `acc_stride(fps)`). Within n frames of either end the stride shrinks
    to the frames available (n_t = min(n, t, T-1-t)); the first and last frames extrapolate
    their two neighbours linearly. For x = sin(ωt) this returns −ω² sin(ωt) · sinc²(ω n dt / 2),
    a low-pass with its −3 dB point near 6.6 Hz for n = 4 at 60 Hz.
    """
    x = np.asarray(x, dtype=float)
    T = x.shape[0]
    if T < 3:
        raise ValueError(f"second_difference needs at least 3 frames, got {T}")
    n = acc_stride(fps) if stride is None else int(stride)
    if n < 1:
        raise ValueError(f"stride={stride} must be >= 1")
    n = min(n, (T - 1) // 2)
    dt = 1.0 / fps
    out = np.empty_like(x)
    out[n : T - n] = (x[: T - 2 * n] + x[2 * n :] - 2.0 * x[n : T - n]) / (n * dt) ** 2
    for k in range(1, n):  # shrinking stride near the ends
        out[k] = (x[0] + x[2 * k] - 2.0 * x[k]) / (k * dt) ** 2
        t = T - 1 - k
        out[t] = (x[t - k] + x[T - 1] - 2.0 * x[t]) / (k * dt) ** 2
    if T >= 5:  # linear extrapolation of the acceleration to the end frames
        out[0] = 2.0 * out[1] - out[2]
        out[T - 1] = 2.0 * out[T - 2] - out[T - 3]
    else:
        out[0] = out[1]
        out[T - 1] = out[T - 2]
    return out


def lowpass(x: np.ndarray, fps: float, cutoff_hz: float = 7.0, order: int = 4,
            padtype: str = "odd") -> np.ndarray:
    """Zero-lag Butterworth low-pass (4th order by default) along axis 0, returned unfiltered
    when too short for filtfilt's padding. `padtype` "even" suits an offset that should stay
    level at the ends (an odd extension carries an end transient on as a slope)."""
    b, a = butter(order, cutoff_hz / (0.5 * fps))
    if x.shape[0] <= 3 * max(len(a), len(b)):
        return x
    return filtfilt(b, a, x, axis=0, padtype=padtype)
