"""Smooth time signals for the procedural generator: keyed curves, Hann smoothing, erosion.

Every procedural channel is built the same way: values keyed at event times, joined linearly,
then convolved with a Hann window (a C1 kernel), which makes the result at least C2 even where
the keyed curve has corners. `erode` (a running minimum over the same half-width) lets a
smoothed curve stay below a bound: Hann weights are positive, sum to one and reach no further
than the half-width, so smooth(min(f, erode(bound))) <= bound everywhere.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from scipy.ndimage import convolve1d, minimum_filter1d


def frame_times(n: int, fps: float) -> np.ndarray:
    """Sample times (s) of n frames at fps, starting at 0."""
    return np.arange(n) / fps


def keyed(
    times: Sequence[float] | np.ndarray, values: Sequence[float] | np.ndarray, t: np.ndarray
) -> np.ndarray:
    """Piecewise-linear curve through (times, values) evaluated at t, held flat outside.

    values may be (K,) or (K, D); repeated times keep the later value (a step)."""
    tk = np.asarray(times, dtype=float)
    vk = np.asarray(values, dtype=float)
    if tk.size == 0:
        raise ValueError("keyed() needs at least one key")
    order = np.argsort(tk, kind="stable")
    tk, vk = tk[order], vk[order]
    if vk.ndim == 1:
        return np.interp(t, tk, vk)
    return np.stack([np.interp(t, tk, vk[:, d]) for d in range(vk.shape[1])], axis=-1)


def hann_kernel(fps: float, half_width_s: float) -> np.ndarray:
    """Normalised Hann window reaching half_width_s either side (at least 3 taps)."""
    r = max(1, int(round(half_width_s * fps)))
    k = np.cos(0.5 * np.pi * np.arange(-r, r + 1) / (r + 1)) ** 2
    return k / k.sum()


def smooth(x: np.ndarray, fps: float, half_width_s: float) -> np.ndarray:
    """Hann-smoothed copy of x along axis 0 (edges extended with the end values)."""
    if half_width_s <= 0:
        return np.array(x, dtype=float)
    return convolve1d(
        np.asarray(x, dtype=float), hann_kernel(fps, half_width_s), axis=0, mode="nearest"
    )


def erode(x: np.ndarray, fps: float, half_width_s: float) -> np.ndarray:
    """Running minimum of x along axis 0 over ±half_width_s (the smoothing kernel's reach)."""
    r = max(1, int(round(half_width_s * fps)))
    return minimum_filter1d(np.asarray(x, dtype=float), size=2 * r + 1, axis=0, mode="nearest")


def smoothstep(s: np.ndarray) -> np.ndarray:
    """Quintic 0→1 ramp with zero first and second derivatives at both ends (s clipped)."""
    s = np.clip(s, 0.0, 1.0)
    return s * s * s * (10.0 + s * (-15.0 + 6.0 * s))


def unwrap_angles(a: Sequence[float]) -> np.ndarray:
    """Angles (rad) made continuous: each differs from the previous by less than π."""
    return np.unwrap(np.asarray(a, dtype=float))
