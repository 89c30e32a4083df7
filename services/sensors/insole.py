"""Insole signals derived from what a device gives: foot contact from vGRF, and vGRF, centre of
pressure and contact from raw pressure cells.

The insole frame (shared with `insole_cop`): origin on the sole under the ankle joint, x toward
the toes, y toward the foot's lateral side. One cell layout serves both feet, since y is lateral
for each.
"""

from __future__ import annotations

import numpy as np

from services.signals import GRAVITY

CONTACT_MIN_N = 20.0  # contact threshold floor, N
CONTACT_BW_FRACTION = 0.03  # …or this fraction of body weight, whichever is larger
CONTACT_RELEASE = 0.5  # contact ends below this fraction of the onset threshold


def contact_threshold(mass_kg: float | None = None) -> float:
    """Force (N) above which a foot is in contact: max(20 N, 3 % of body weight)."""
    if mass_kg is None:
        return CONTACT_MIN_N
    if not mass_kg > 0:
        raise ValueError(f"mass_kg={mass_kg} must be positive")
    return max(CONTACT_MIN_N, CONTACT_BW_FRACTION * mass_kg * GRAVITY)


def derive_contact(grf: np.ndarray, mass_kg: float | None = None) -> np.ndarray:
    """Foot contact (T, 2) of 0/1 from vGRF (T, 2) in N, with hysteresis.

    A foot goes on contact when its force reaches `contact_threshold(mass_kg)` and off when it
    drops to half of that; in between it keeps its state. Frames before the first decisive one
    take that frame's state; a foot that is never decisive is in contact when above the middle.
    """
    grf = np.asarray(grf, dtype=np.float64)
    if grf.ndim != 2 or grf.shape[1] != 2:
        raise ValueError(f"grf has shape {grf.shape}; expected (T, 2) forces in N")
    on = contact_threshold(mass_kg)
    off = CONTACT_RELEASE * on
    out = np.zeros(grf.shape)
    T = grf.shape[0]
    frames = np.arange(T)
    for side in range(2):
        g = grf[:, side]
        state = np.full(T, -1, dtype=np.int8)
        state[g >= on] = 1
        state[g <= off] = 0
        decided = state >= 0
        if not decided.any():
            out[:, side] = g >= 0.5 * (on + off)
            continue
        last = np.maximum.accumulate(np.where(decided, frames, -1))
        last[last < 0] = int(np.flatnonzero(decided)[0])
        out[:, side] = state[last]
    return out


def derive_insole_from_cells(
    pressure_kpa: np.ndarray, cells: np.ndarray, mass_kg: float | None = None
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """vGRF (T, 2) N, CoP (T, 2, 2) m and contact (T, 2) from raw pressure cells.

    pressure_kpa (T, 2, K): per foot and cell, kPa (negative readings count as 0); cells (K, 3):
    x, y (m, insole frame) and area (m²) of each cell. vGRF = Σ p·A; CoP = the force-weighted
    mean cell centre (0 where the foot carries no force); contact from `derive_contact`.
    """
    p = np.asarray(pressure_kpa, dtype=np.float64)
    c = np.asarray(cells, dtype=np.float64)
    if c.ndim != 2 or c.shape[1] != 3:
        raise ValueError(f"cells has shape {c.shape}; expected (K, 3): x m, y m, area m²")
    if p.ndim != 3 or p.shape[1] != 2 or p.shape[2] != c.shape[0]:
        raise ValueError(
            f"pressure_kpa has shape {p.shape}; expected (T, 2, {c.shape[0]}) for the given cells"
        )
    if (c[:, 2] <= 0).any():
        raise ValueError("cells: every cell area (third column, m²) must be positive")
    force = np.clip(p, 0.0, None) * 1e3 * c[:, 2]  # kPa·m² → N, (T, 2, K)
    grf = force.sum(axis=-1)
    moment = np.einsum("tfk,kc->tfc", force, c[:, :2])
    loaded = grf > 1e-9
    cop = np.where(loaded[..., None], moment / np.where(loaded, grf, 1.0)[..., None], 0.0)
    return grf, cop, derive_contact(grf, mass_kg)
