"""Time alignment of a raw recording's devices onto one clock, and resampling to 60 Hz.

Devices whose timestamps share a time base (`RawRecording.shared_clock`) are aligned by their
timestamps. Otherwise each device's clock is tied to the reference device's (the left insole,
else the first device) by a sync event all devices feel: a stomp or a small jump while
standing: a sharp transient of the accelerometer norm (high-passed, above TAP_THRESHOLD) with
the device still before and after it (|a| within QUIET_MS2 of its local mean and the
angular rate below QUIET_GYRO over QUIET_S on either side, so steps do not count), timed at
its peak with sub-sample parabolic interpolation (a few milliseconds: the impact lasts about a
sample). The same number of events on every device gives the offset as their mean lag and,
when they span DRIFT_MIN_SPAN_S or more (a stomp at the start and at the end of a long
recording), each clock's drift as a line through the event times; shorter spans leave the
drift at 0 (100 ppm is 6 ms over a minute, under half a 60 Hz frame).

An insole without an IMU of its own, on its own clock, is tied to its foot IMU's clock by the
same events seen in its total force (`insole_clock`): the stomp's force transient (above
FORCE_TAP of the force's stance level, the force steady before and after it) against the foot
IMU's acceleration impacts. Every pairing of a force event with an impact proposes an offset;
the offset that pairs the most events within MATCH_S wins, refined as their mean lag (and a
drift line over a minute or more). No force event, or two offsets pairing as many events, is
refused as ambiguous; the quality keeps the pairs and their lag spread.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.interpolate import make_interp_spline
from scipy.ndimage import uniform_filter1d

from services.body import rotations as rot
from services.sensors.devices.raw import IMU_LOCATIONS, DeviceImportError, RawRecording
from services.signals import acc_stride

FPS = 60.0
TAP_THRESHOLD = (4.0, 4.0, 15.0, 15.0)  # m/s² above the local mean: wrists, feet
TAP_SMOOTH_S = 0.1  # the local mean that the high-pass removes
DRIFT_MIN_SPAN_S = 60.0
QUIET_S, QUIET_GAP_S, QUIET_MS2, QUIET_GYRO = 0.4, 0.15, 1.0, 0.3
FORCE_TAP, FORCE_QUIET = 0.25, 0.05  # of the force's stance level (its 95th percentile)
MATCH_S = 0.03  # a force event and an impact this close are the same event
MAX_DRIFT = 200e-6  # clocks drift apart at most this much (crystals: tens of ppm)


@dataclass
class Clock:
    """A device clock on the reference clock: t_ref = (t_device − offset) / (1 + drift)."""

    offset_s: float = 0.0
    drift: float = 0.0
    method: str = "timestamps"
    events: int | None = None  # sync events paired with the reference (insole_clock)
    spread_ms: float | None = None  # their lag spread (std) after the fit

    def to_reference(self, t: np.ndarray) -> np.ndarray:
        return (t - self.offset_s) / (1.0 + self.drift)


def device_clocks(raw: RawRecording) -> dict[str, str]:
    """Location → the device (clock) it belongs to: a foot IMU inside an insole shares its
    clock."""
    out = {}
    for k, loc in enumerate(IMU_LOCATIONS):
        side = ("left", "right")[k - 2] if k >= 2 else None
        inside = side is not None and loc not in raw.imus
        out[loc] = f"{side}_insole" if inside else loc
    return out


def _quiet(hp: np.ndarray, gyro: np.ndarray, i: int, rate: float,
           hp_max: float = QUIET_MS2) -> bool:
    gap, span = int(QUIET_GAP_S * rate), int(QUIET_S * rate)
    for w in (slice(max(0, i - gap - span), max(0, i - gap)), slice(i + gap, i + gap + span)):
        if len(hp[w]) < span // 2 or np.abs(hp[w]).max() > hp_max or \
                gyro[w].max() > QUIET_GYRO:
            return False
    return True


def _high_pass(t: np.ndarray, x: np.ndarray) -> tuple[np.ndarray, float]:
    rate = (len(t) - 1) / (t[-1] - t[0])
    return x - uniform_filter1d(x, max(3, int(TAP_SMOOTH_S * rate)), mode="nearest"), rate


def tap_times(t: np.ndarray, acc: np.ndarray, gyro: np.ndarray, threshold: float
              ) -> list[float]:
    """Times of sync events (see the module docstring), device clock."""
    hp, _ = _high_pass(t, np.linalg.norm(acc, axis=1))
    return _peaks(t, hp, threshold, np.linalg.norm(gyro, axis=1), QUIET_MS2)


def force_tap_times(t: np.ndarray, force: np.ndarray) -> list[float]:
    """Times of sync events in an insole's total force (any unit), device clock."""
    level = float(np.percentile(force, 95))
    if level <= 0:
        return []
    hp, _ = _high_pass(t, force / level)
    return _peaks(t, hp, FORCE_TAP, np.zeros(len(t)), FORCE_QUIET)


def _peaks(t: np.ndarray, hp: np.ndarray, threshold: float, w: np.ndarray, hp_max: float
           ) -> list[float]:
    """Peaks of the high-passed `hp` over `threshold`, quiet on either side, interpolated."""
    rate = (len(t) - 1) / (t[-1] - t[0])
    above = np.flatnonzero(hp > threshold)
    out: list[float] = []
    half = max(1, int(0.05 * rate))
    while above.size:
        i0 = above[0]
        seg = slice(max(1, i0 - half), min(len(t) - 1, i0 + half))
        i = seg.start + int(np.argmax(hp[seg]))
        if _quiet(hp, w, i, rate, hp_max):
            y0, y1, y2 = hp[i - 1], hp[i], hp[i + 1]
            den = y0 - 2 * y1 + y2
            frac = 0.5 * (y0 - y2) / den if den < 0 else 0.0
            out.append(float(t[i] + frac * (t[i + 1] - t[i])))
        above = above[above > i + 5 * half]
    return out


def align(raw: RawRecording,
          streams: dict[str, tuple[np.ndarray, np.ndarray, np.ndarray]]) -> dict[str, Clock]:
    """Each device's Clock. `streams`: device → (time, accelerometer, gyroscope) of one IMU
    in it."""
    devices = list(streams)
    if raw.shared_clock:
        return {d: Clock() for d in devices}
    ref = "left_insole" if "left_insole" in streams else devices[0]
    taps = {}
    for d, (t, acc, gyro) in streams.items():
        k = IMU_LOCATIONS.index(d) if d in IMU_LOCATIONS else 2 + ("right" in d)
        taps[d] = tap_times(t, acc, gyro, TAP_THRESHOLD[k])
        if not taps[d]:
            raise DeviceImportError(
                f"{raw.source}: the device clocks are independent and {d} shows no sync "
                "event (a stomp or a small jump while standing still); record one, or give "
                "timestamps on a shared clock")
    out = {}
    for d in devices:
        n = len(taps[d]) if len(taps[d]) == len(taps[ref]) else 1
        mine, theirs = np.array(taps[d][:n]), np.array(taps[ref][:n])
        if n >= 2 and theirs[-1] - theirs[0] >= DRIFT_MIN_SPAN_S:
            drift, offset = np.polyfit(theirs, mine, 1)
            out[d] = Clock(float(offset), float(drift - 1.0), f"{n} sync events")
        else:
            out[d] = Clock(float(np.mean(mine - theirs)), 0.0,
                           f"{n} sync event" + ("s" if n > 1 else ""))
    return out


def insole_clock(name: str, t: np.ndarray, force: np.ndarray, impacts: list[float],
                 foot: str) -> Clock:
    """The Clock of an insole without an IMU of its own (see the module docstring): `t`,
    `force` its samples, `impacts` its foot IMU's sync events on the reference clock."""
    mine = np.array(force_tap_times(t, force))
    if not mine.size or not impacts:
        raise DeviceImportError(
            f"{name}: its clock is independent and it has no IMU of its own, so it is aligned "
            f"by a sync event seen in its force and by {foot}; "
            + ("its force shows none" if not mine.size else f"{foot} shows none")
            + " (stomp once while standing still, or give timestamps on a shared clock)")
    theirs = np.array(impacts)
    d = mine[:, None] - theirs[None, :]
    lag, at = d.ravel(), np.broadcast_to(theirs[None, :], d.shape).ravel()

    def agree(k: int) -> np.ndarray:
        # pairings whose lag is pairing k's, up to the drift their time apart allows
        return np.abs(lag - lag[k]) < MATCH_S + MAX_DRIFT * np.abs(at - at[k])

    votes = np.array([agree(k).sum() for k in range(lag.size)])
    k_best = int(np.argmax(votes))
    best = float(lag[k_best])
    rivals = ~agree(k_best) & (np.abs(lag - best) >= 2 * MATCH_S)
    if rivals.any() and votes[rivals].max() >= votes.max():
        other = float(lag[rivals][np.argmax(votes[rivals])])
        raise DeviceImportError(
            f"{name}: cannot align its clock to {foot}: {len(mine)} force events and "
            f"{len(theirs)} impacts pair as well at offsets {best:.3f} s and {other:.3f} s; "
            "stomp once (or once at the start and once at the end) while standing still")
    i, j = np.nonzero(agree(k_best).reshape(d.shape))
    keep = np.unique(i, return_index=True)[1]  # one impact per force event
    a, b = mine[i[keep]], theirs[j[keep]]
    if len(a) >= 2 and b[-1] - b[0] >= DRIFT_MIN_SPAN_S:
        drift, offset = np.polyfit(b, a, 1)
        drift -= 1.0
    else:
        drift, offset = 0.0, float(np.mean(a - b))
    spread = float(np.std(a - (offset + (1 + drift) * b))) * 1000.0
    return Clock(float(offset), float(drift), f"{len(a)} force event{'s' * (len(a) > 1)} "
                 f"paired with {foot}'s impacts", len(a), round(spread, 3))


def grid(spans: list[tuple[float, float]]) -> np.ndarray:
    """The 60 Hz reference-clock times covered by every device."""
    a, b = max(s[0] for s in spans), min(s[1] for s in spans)
    if b - a < 2.0:
        raise DeviceImportError(f"the devices overlap for {max(b - a, 0):.2f} s; a session "
                                "needs at least 2 s recorded by all of them")
    return a + np.arange(int(np.floor((b - a) * FPS)) + 1) / FPS


def linear(t_src: np.ndarray, x: np.ndarray, t: np.ndarray) -> np.ndarray:
    """x (N, …) sampled at t_src, linearly interpolated at t."""
    flat = x.reshape(len(t_src), -1)
    out = np.stack([np.interp(t, t_src, flat[:, k]) for k in range(flat.shape[1])], 1)
    return out.reshape(len(t), *x.shape[1:])


def slerp(t_src: np.ndarray, q: np.ndarray, t: np.ndarray) -> np.ndarray:
    """Quaternions (N, 4) sampled at t_src, spherically interpolated at t."""
    f = np.interp(t, t_src, np.arange(len(t_src)))
    i0 = np.clip(np.floor(f).astype(int), 0, len(t_src) - 2)
    return rot.quat_normalize(rot.quat_slerp(q[i0], q[i0 + 1], f - i0))


def band(t_src: np.ndarray, a: np.ndarray, t: np.ndarray) -> np.ndarray:
    """Accelerations (N, …) sampled at t_src, band-limited as the training data's at t: the
    second difference over ±acc_stride(FPS) frames of the path whose acceleration is `a`
    (linear between samples), which is a's mean under a triangle window of that half-width.
    Computed exactly at the device rate, through a's double integral, so the band does not
    depend on the device's rate or on where its samples fall."""
    h = acc_stride(FPS) / FPS
    x = make_interp_spline(t_src, a, k=1, axis=0).antiderivative(2)
    return (x(t - h) + x(t + h) - 2.0 * x(t)) / h ** 2
