"""Foot contact from markers and force plates, and the treadmill belt. From the markers: Zeni
et al. (2008) events (heel farthest ahead of the sacrum = initial contact, toe farthest behind
= toe off) and wherever the foot stands still. A force plate measures a foot where its CoP is
within PLATE_FOOT_M of that foot's heel–toe line and the other foot is clear of it
(PLATE_CLEAR_M); it then gives that foot's vertical force and CoP and the stance's edges. A
treadmill is the stance foot moving backward faster than TREADMILL_SPEED; lab_session turns it
into its overground equivalent: every position gets −v_belt·t (accelerations, hence the IMUs,
are unchanged), so trajectories, speed and stride length read as over ground.
"""

from __future__ import annotations

import numpy as np
from scipy.signal import find_peaks

from services.analysis.events import SIDES, SideEvents
from services.lab.geometry import unit
from services.lab.recording import LabRecording
from services.lab.segments import _Body
from services.signals import contact_runs, lowpass

FORCE_LOWPASS_HZ = 25.0
CONTACT_N = 20.0
PLATE_FOOT_M = 0.10  # CoP within this distance of the heel–toe line: the foot is on the plate
PLATE_CLEAR_M = 0.15  # …and the other foot at least this far away
TREADMILL_SPEED = 0.3  # m/s of the stance foot
ZENI_MIN_STEP_S = 0.35
ZENI_PROMINENCE_M = 0.05
STILL_FOOT_SPEED = 0.25  # m/s: a foot this slow and this low is standing
STILL_FOOT_HEIGHT = 0.03
STILL_S = 0.15  # a still period lasts at least this long


def zeni_events(b: _Body) -> dict[str, SideEvents]:
    """Initial contact / toe off by Zeni et al. (2008): maxima of the heel's and minima of the
    toe's position ahead of the sacrum along the pelvis's forward axis."""
    fwd = unit(np.concatenate([b.pelvis[..., :2, 0], np.zeros((b.pelvis.shape[0], 1))], -1))
    sac = b.m["sacrum"]
    out = {}
    dist = max(1, int(ZENI_MIN_STEP_S * b.rate * 2))
    for side in SIDES:
        heel = ((b.m[f"{side}_heel"] - sac) * fwd).sum(-1)
        toe = ((b.m[f"{side}_toe"] - sac) * fwd).sum(-1)
        ic, _ = find_peaks(heel, distance=dist, prominence=ZENI_PROMINENCE_M)
        to, _ = find_peaks(-toe, distance=dist, prominence=ZENI_PROMINENCE_M)
        out[side] = SideEvents(ic / b.rate, to / b.rate)
    return out


def still_feet(b: _Body) -> np.ndarray:
    """Feet (T, 2) standing still: heel and toe markers both slower than STILL_FOOT_SPEED and
    the lower within STILL_FOOT_HEIGHT of that foot's floor level, for at least STILL_S."""
    out = np.zeros((b.m["left_heel"].shape[0], 2), bool)
    for s, side in enumerate(SIDES):
        heel, toe = b.m[f"{side}_heel"], b.m[f"{side}_toe"]
        speed = np.maximum(*(np.linalg.norm(np.gradient(x, 1.0 / b.rate, axis=0), axis=-1)
                             for x in (heel, toe)))
        low = np.minimum(heel[:, 2], toe[:, 2])
        ok = (speed < STILL_FOOT_SPEED) & (low < np.percentile(low, 2) + STILL_FOOT_HEIGHT)
        for a, e in contact_runs(ok):
            if (e - a + 1) / b.rate >= STILL_S:
                out[a:e + 1, s] = True
    return out


def _segment_distance(p: np.ndarray, a: np.ndarray, c: np.ndarray) -> np.ndarray:
    """Horizontal distance (T,) from points p to the segments a–c."""
    p, a, c = p[..., :2], a[..., :2], c[..., :2]
    d = c - a
    t = np.clip(((p - a) * d).sum(-1) / np.maximum((d * d).sum(-1), 1e-12), 0.0, 1.0)
    return np.linalg.norm(p - (a + t[..., None] * d), axis=-1)


def _plates_at(rec: LabRecording, times: np.ndarray) -> list[tuple[np.ndarray, np.ndarray]]:
    """Each plate's force (T, 3) and CoP (T, 3) low-passed and sampled at `times` (s from the
    first marker frame); CoP NaN where the plate is unloaded."""
    out = []
    for pl in rec.plates:
        f = np.nan_to_num(pl.force)
        cop = np.nan_to_num(pl.cop)
        loaded = f[:, 2] > CONTACT_N / 4
        moment = cop[:, :2] * np.where(loaded, f[:, 2], 0.0)[:, None]
        if pl.rate > 2 * FORCE_LOWPASS_HZ * 1.2:
            f = lowpass(f, pl.rate, FORCE_LOWPASS_HZ)
            moment = lowpass(moment, pl.rate, FORCE_LOWPASS_HZ)
        tp = np.arange(f.shape[0]) / pl.rate
        fi = np.stack([np.interp(times, tp, f[:, k], left=0.0, right=0.0) for k in range(3)], -1)
        mi = np.stack([np.interp(times, tp, moment[:, k], left=0.0, right=0.0)
                       for k in range(2)], -1)
        on = fi[:, 2] > CONTACT_N / 4
        ci = np.full((len(times), 3), np.nan)
        ci[on, :2] = mi[on] / fi[on, 2:3]
        ci[on, 2] = np.interp(times, tp, cop[:, 2])[on]
        out.append((fi, ci))
    return out


def _feet_on_plates(b: _Body, plates: list[tuple[np.ndarray, np.ndarray]],
                    down: np.ndarray, sides: list[int | None] | None = None
                    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Per foot (T, 2): measured vertical force, CoP (T, 2, 3), whether a plate measures it
    (its CoP under that foot and the other foot, if on the ground (`down`, T×2), clear of it;
    a foot near a loaded plate it is not alone on is not measured; a plate the file assigns to
    a foot (`sides`) measures that foot wherever it is loaded), and the index of the plate
    carrying it (−1: none)."""
    T = b.m["left_heel"].shape[0]
    fz = np.zeros((T, 2))
    moment = np.zeros((T, 2, 2))
    measured = np.zeros((T, 2), bool)
    spoiled = np.zeros((T, 2), bool)
    owner = np.full((T, 2), -1)
    best = np.zeros((T, 2))
    for i, (f, cop) in enumerate(plates):
        loaded = f[:, 2] > CONTACT_N
        d = np.stack([_segment_distance(np.nan_to_num(cop), b.m[f"{s}_heel"], b.m[f"{s}_toe"])
                      for s in SIDES], -1)
        side = sides[i] if sides else None
        for s in range(2):
            clear = (d[:, 1 - s] > PLATE_CLEAR_M) | ~down[:, 1 - s]
            mine = loaded & (d[:, s] < PLATE_FOOT_M) & clear if side is None else \
                loaded & (side == s)
            fz[mine, s] += f[mine, 2]
            moment[mine, s] += f[mine, 2:3] * cop[mine, :2]
            measured[mine, s] = True
            if side is None:
                spoiled[loaded & ~mine & (d[:, s] < PLATE_CLEAR_M), s] = True
            top = mine & (f[:, 2] > best[:, s])
            owner[top, s] = i
            best[top, s] = f[top, 2]
    measured &= ~spoiled
    owner[~measured] = -1
    cop_out = np.full((T, 2, 3), np.nan)
    ok = measured & (fz > 0)
    cop_out[..., :2][ok] = moment[ok] / fz[ok][:, None]
    cop_out[..., 2][ok] = 0.0
    return np.where(measured, fz, 0.0), cop_out, measured, owner


def _merge_contact(marker: np.ndarray, loaded: np.ndarray, owner: np.ndarray,
                   plates: list[tuple[np.ndarray, np.ndarray]], rate: float) -> np.ndarray:
    """Marker-based contact, with each stance's edges taken from the plate that measures it
    where that plate is unloaded just outside the edge (a clean landing / lift-off on it)."""
    c = marker.astype(bool).copy()
    T = c.shape[0]
    pad = int(0.15 * rate)
    for s in range(2):
        for la, le in contact_runs(loaded[:, s]):
            lo, hi = max(0, la - pad), min(T, le + pad + 1)
            runs = [(a, e) for a, e in contact_runs(c[:, s]) if e >= lo and a < hi]
            a = min([la, *[r[0] for r in runs]])
            e = max([le, *[r[1] for r in runs]])
            fa, fe = plates[owner[la, s]][0][:, 2], plates[owner[le, s]][0][:, 2]
            start = la if la == 0 or fa[la - 1] < CONTACT_N else a
            end = le if le == T - 1 or fe[le + 1] < CONTACT_N else e
            c[a:e + 1, s] = False
            c[start:end + 1, s] = True
    return c


def _belt_velocity(b: _Body, contact: np.ndarray) -> np.ndarray:
    """The treadmill belt's velocity (3,) m/s: the median velocity of the stance feet (zero
    when it is slower than TREADMILL_SPEED, i.e. over ground)."""
    vels = []
    for s in range(2):
        v = np.gradient(b.ajc[s], 1.0 / b.rate, axis=0)
        inner = contact[:, s].copy()
        for a, e in contact_runs(contact[:, s]):  # middle half of each stance
            q = (e - a) // 4
            inner[a:e + 1] = False
            inner[a + q:e - q + 1] = True
        if inner.any():
            vels.append(v[inner])
    if not vels:
        return np.zeros(3)
    med = np.median(np.concatenate(vels), axis=0)
    med[2] = 0.0
    return med if np.hypot(med[0], med[1]) > TREADMILL_SPEED else np.zeros(3)
