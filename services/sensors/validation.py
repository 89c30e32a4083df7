"""Session format v1 (DESIGN §5): the validation of arrays and metadata against the schema
(`services.sensors.schema`).

`validate(raw, meta)` checks raw arrays (name → array) and a metadata dict against format v1 and
returns every problem it finds, each naming the field, the frames and sensor affected and the
expected unit or range, in words a clinician can act on. It never stops at the first problem.
`truth_*` arrays (ground truth of synthetic sessions) are not part of the upload contract and are
ignored here.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from services.sensors.meta_checks import check_meta
from services.sensors.schema import (
    ACC_LIMIT,
    ARRAYS,
    COP_LIMIT_M,
    FROM_CELLS,
    G_UNIT_MEAN_BAND,
    G_UNIT_MIN_DURATION_S,
    GRAVITY_MEAN_BAND,
    GRF_TOLERANCE_N,
    MAX_DURATION_S,
    MAX_RUNS_LISTED,
    MIN_DURATION_S,
    PRESSURE_TOLERANCE_KPA,
    QUAT_NORM_TOL,
    RATE_MISMATCH,
    REQUIRED,
    SAMPLE_RATE_RANGE_HZ,
    SENSOR_NAMES,
    Problem,
    Report,
    did_you_mean,
)


def frame_runs(mask: np.ndarray) -> list[tuple[int, int]]:
    """Inclusive (first, last) frame index of each run of True in a 1-D mask."""
    d = np.diff(np.concatenate([[0], mask.astype(np.int8), [0]]))
    starts = np.flatnonzero(d == 1)
    ends = np.flatnonzero(d == -1) - 1
    return list(zip(starts.tolist(), ends.tolist(), strict=True))


def describe_runs(mask: np.ndarray) -> str:
    """'frames 30–41, 50' for a mask; the first few runs, then how many more."""
    runs = frame_runs(mask)
    parts = [f"{a}" if a == b else f"{a}–{b}" for a, b in runs[:MAX_RUNS_LISTED]]
    more = len(runs) - MAX_RUNS_LISTED
    text = "frame " if len(runs) == 1 and runs[0][0] == runs[0][1] else "frames "
    text += ", ".join(parts)
    return text + (f" and {more} more run(s)" if more > 0 else "")


def validate(raw: dict[str, np.ndarray], meta: dict | None) -> list[Problem]:
    """Every problem of raw session arrays and metadata against format v1 (empty: valid)."""
    rep = Report()
    rate_meta = check_meta(meta, rep)
    arrays = {k: v for k, v in raw.items() if not k.startswith("truth_")}
    _check_names(arrays, rep)
    good = _check_shapes(arrays, rep)
    finite = _check_finite(good, rep)
    rate = _check_time(good, finite, rate_meta, rep)
    _check_duration(good, rate, rep)
    _check_values(good, finite, rep, rate)
    return rep.problems


# ---------------------------------------------------------------- arrays: names and shapes


def _check_names(arrays: dict[str, Any], rep: Report) -> None:
    for name in arrays:
        if name not in ARRAYS and name != "meta":
            rep.add(
                name,
                "unknown array name"
                + did_you_mean(name, list(ARRAYS))
                + "; format v1 arrays are "
                + ", ".join(ARRAYS)
                + " (and truth_* for ground truth)",
            )
    for name in REQUIRED:
        if name in arrays:
            continue
        if name in FROM_CELLS and "insole_pressure" in arrays:
            continue
        rep.add(name, f"missing: expected {ARRAYS[name].layout}")
    if "insole_pressure" in arrays and "insole_cells" not in arrays:
        rep.add(
            "insole_cells",
            "missing: insole_pressure needs the cell layout, " + ARRAYS["insole_cells"].layout,
        )
    if "insole_cells" in arrays and "insole_pressure" not in arrays:
        rep.add(
            "insole_pressure",
            "missing: insole_cells is given without the pressures, "
            + ARRAYS["insole_pressure"].layout,
        )


def _shape_text(shape: tuple[int, ...]) -> str:
    return "×".join(str(s) for s in shape) if shape else "a single value"


def _check_shapes(arrays: dict[str, Any], rep: Report) -> dict[str, np.ndarray]:
    """Arrays whose type and trailing shape are right, as float64; frame counts agree or not."""
    good: dict[str, np.ndarray] = {}
    for name, spec in ARRAYS.items():
        if name not in arrays:
            continue
        arr = np.asarray(arrays[name])
        if arr.dtype.kind == "c":
            rep.add(name, "holds complex numbers; every sample must be a real number")
            continue
        if not (np.issubdtype(arr.dtype, np.number) or arr.dtype == bool):
            rep.add(name, f"must hold numbers, got values of type {arr.dtype}")
            continue
        dims = arr.shape[1:] if spec.per_frame else arr.shape  # frames may number 0
        ok = arr.ndim == len(spec.trailing) + spec.per_frame and all(
            got >= 1 if want is None else got == want
            for want, got in zip(spec.trailing, dims, strict=True)
        )
        if not ok:
            rep.add(name, f"has shape {_shape_text(arr.shape)}; expected {spec.layout}")
            continue
        good[name] = arr.astype(np.float64)
    ref = next((n for n in ARRAYS if n in good and ARRAYS[n].per_frame), None)
    if ref is not None:
        T = good[ref].shape[0]
        for name in list(good):
            if ARRAYS[name].per_frame and good[name].shape[0] != T:
                rep.add(
                    name,
                    f"has {good[name].shape[0]} frames but {ref} has {T}; every "
                    "per-sample array needs one row per sample",
                )
    if "insole_pressure" in good and "insole_cells" in good:
        k_p, k_c = good["insole_pressure"].shape[2], good["insole_cells"].shape[0]
        if k_p != k_c:
            rep.add("insole_cells", f"describes {k_c} cells but insole_pressure has {k_p}")
    return good


# ---------------------------------------------------------------- arrays: values


def _channel_masks(name: str, bad: np.ndarray) -> list[tuple[str, np.ndarray]]:
    """Per-channel frame masks of a (T, C, …) boolean array, or one mask for (T,)."""
    spec = ARRAYS[name]
    if not spec.channels:
        m = bad.reshape(bad.shape[0], -1).any(axis=1) if bad.ndim > 1 else bad
        return [("", m)]
    per = bad.reshape(bad.shape[0], bad.shape[1], -1).any(axis=2)
    return [(spec.channels[c], per[:, c]) for c in range(per.shape[1])]


def _report_frames(rep: Report, name: str, bad: np.ndarray, what: str, extra: str = "") -> None:
    """One problem per channel with bad frames: '<n> <what> in frames a–b (channel)<extra>';
    `what` has '{s}' where its noun takes a plural s."""
    for channel, mask in _channel_masks(name, bad):
        n = int(mask.sum())
        if n:
            where = f" ({channel})" if channel else ""
            noun = what.format(s="" if n == 1 else "s")
            rep.add(name, f"{n} {noun} in {describe_runs(mask)}{where}{extra}")


def _check_finite(good: dict[str, np.ndarray], rep: Report) -> dict[str, np.ndarray]:
    """Report NaN/inf runs; returns per-array masks of fully finite entries (last axis)."""
    finite: dict[str, np.ndarray] = {}
    for name, arr in good.items():
        ok = np.isfinite(arr)
        if name == "insole_cells":
            rows = ~ok.all(axis=1)
            if rows.any():
                rep.add(
                    name,
                    f"{int(rows.sum())} cell(s) with non-finite values (rows "
                    + ", ".join(str(i) for i in np.flatnonzero(rows)[:10])
                    + ")",
                )
            finite[name] = ok.all(axis=1)
            continue
        _report_frames(
            rep,
            name,
            ~ok,
            "non-finite sample{s}",
            " — every sample must be a number; trim or fill gaps before upload",
        )
        # vectors count as one entry (a sensor's sample); scalars stay per element
        finite[name] = ok.all(-1) if name in ("imu_ori", "imu_acc", "insole_cop") else ok
    return finite


def _check_time(
    good: dict[str, np.ndarray],
    finite: dict[str, np.ndarray],
    rate_meta: float | None,
    rep: Report,
) -> float | None:
    """Monotonic time and a sample rate in range; returns the effective rate (Hz) or None."""
    lo, hi = SAMPLE_RATE_RANGE_HZ
    if "time" not in good:
        if rate_meta is None and not rep.has("time") and not rep.has("meta.sample_rate_hz"):
            rep.add(
                "time", "missing: give a time array (seconds) or sample_rate_hz in the metadata"
            )
        return rate_meta
    t = good["time"]
    if t.shape[0] < 2 or not finite["time"].all():
        return rate_meta
    dt = np.diff(t)
    bad = dt <= 0
    if bad.any():
        i = int(np.flatnonzero(bad)[0]) + 1
        rep.add(
            "time",
            f"not strictly increasing at {int(bad.sum())} frame(s) (first at frame "
            f"{i}: {t[i - 1]:.6g} s → {t[i]:.6g} s); time must rise with every sample",
        )
        return rate_meta
    rate = 1.0 / float(np.median(dt))
    if not lo <= rate <= hi:
        rep.add(
            "time",
            f"sample rate {rate:.4g} Hz (median spacing {1 / rate:.4g} s) is outside "
            f"the supported {lo:g}–{hi:g} Hz; is time in seconds?",
        )
        return None
    if rate_meta is not None and abs(rate_meta - rate) > RATE_MISMATCH * rate:
        rep.add(
            "meta.sample_rate_hz",
            f"{rate_meta:g} Hz disagrees with the time array "
            f"({rate:.4g} Hz); fix it or leave it out",
        )
    return rate


def _check_duration(good: dict[str, np.ndarray], rate: float | None, rep: Report) -> None:
    ref = next((n for n in ARRAYS if n in good and ARRAYS[n].per_frame), None)
    if ref is None or rate is None:
        return
    T = good[ref].shape[0]
    seconds = T / rate
    if seconds < MIN_DURATION_S:
        rep.add(
            "time",
            f"the recording lasts {seconds:.3g} s ({T} samples at {rate:.4g} Hz); "
            f"at least {MIN_DURATION_S:g} s is needed",
        )
    elif seconds > MAX_DURATION_S:
        rep.add(
            "time",
            f"the recording lasts {seconds / 3600:.3g} h; at most "
            f"{MAX_DURATION_S / 3600:g} h per session: split it into several uploads",
        )


def _check_values(
    good: dict[str, np.ndarray], finite: dict[str, np.ndarray], rep: Report, rate: float | None
) -> None:
    if "imu_ori" in good:
        _check_quaternions(good["imu_ori"], finite["imu_ori"], rep)
    if "imu_acc" in good:
        _check_acc(good["imu_acc"], finite["imu_acc"], rep, rate)
    if "insole_grf" in good:
        g = good["insole_grf"]
        bad = finite["insole_grf"] & (g < -GRF_TOLERANCE_N)
        low = float(np.min(np.where(bad, g, 0.0)))
        _report_frames(
            rep,
            "insole_grf",
            bad,
            "negative force sample{s}",
            f", down to {low:.4g} N; vertical force must be ≥ 0 N (beyond "
            f"−{GRF_TOLERANCE_N:g} N of sensor offset): re-zero the insole",
        )
    if "insole_cop" in good:
        c = np.abs(good["insole_cop"])
        bad = finite["insole_cop"][..., None] & (c > COP_LIMIT_M)
        peak = float(np.max(np.where(bad, c, 0.0)))
        hint = " — the values look like mm or cm" if peak > 3.0 else ""
        _report_frames(
            rep,
            "insole_cop",
            bad,
            f"sample{{s}} beyond ±{COP_LIMIT_M:g} m",
            f" (up to {peak:.4g}); expected the centre of pressure in metres in the "
            f"insole frame{hint}",
        )
    if "insole_contact" in good:
        c = good["insole_contact"]
        bad = finite["insole_contact"] & (c != 0) & (c != 1)
        if bad.any():
            vals = ", ".join(f"{v:g}" for v in np.unique(c[bad])[:5])
            _report_frames(
                rep,
                "insole_contact",
                bad,
                "sample{s} other than 0 or 1",
                f" (values {vals}); contact must be 0 (off) or 1 (on)",
            )
    if "insole_pressure" in good:
        p = good["insole_pressure"]
        bad = finite["insole_pressure"] & (p < -PRESSURE_TOLERANCE_KPA)
        _report_frames(
            rep,
            "insole_pressure",
            bad,
            "frame{s} with negative cell pressure",
            f"; pressure must be ≥ 0 kPa (beyond −{PRESSURE_TOLERANCE_KPA:g} kPa)",
        )
    if "insole_cells" in good:
        _check_cells(good["insole_cells"], finite["insole_cells"], rep)


def _check_quaternions(q: np.ndarray, ok: np.ndarray, rep: Report) -> None:
    norm = np.linalg.norm(np.where(ok[..., None], q, 0.0), axis=-1)
    bad = ok & (np.abs(norm - 1.0) > QUAT_NORM_TOL)
    if not bad.any():
        return
    typical = float(np.median(norm[bad]))
    if typical < 1e-3:
        hint = "they are zero: no orientation was recorded"
    else:
        hint = (
            "normalise them, and check they are quaternions (w, x, y, z), not Euler "
            "angles or raw device counts"
        )
    _report_frames(
        rep,
        "imu_ori",
        bad,
        "sample{s} far from unit norm",
        f" (typical ‖q‖ {typical:.3g}; expected 1 ± {QUAT_NORM_TOL:g}): {hint}",
    )


def _check_acc(a: np.ndarray, ok: np.ndarray, rep: Report, rate: float | None) -> None:
    mag = np.linalg.norm(np.where(ok[..., None], a, 0.0), axis=-1)
    bad = ok & (mag > ACC_LIMIT)
    peak = float(mag[bad].max()) if bad.any() else 0.0
    _report_frames(
        rep,
        "imu_acc",
        bad,
        f"sample{{s}} beyond 16 g ({ACC_LIMIT:.0f} m/s²)",
        f", up to {peak:.4g} m/s²; expected free acceleration in m/s²: check the "
        "unit (not mm/s² or cm/s²)",
    )
    gravity, in_g = [], []
    long_enough = rate is not None and a.shape[0] / rate >= G_UNIT_MIN_DURATION_S
    for s, name in enumerate(SENSOR_NAMES):
        if not ok[:, s].any():
            continue
        # Free acceleration averages to about 0 (velocity stays bounded): a steady offset the
        # size of gravity in most samples means gravity was left in.
        m = mag[ok[:, s], s]
        typical = float(np.median(m))
        steady = float(np.linalg.norm(a[ok[:, s], s].mean(axis=0))) >= 0.5 * typical
        if steady and GRAVITY_MEAN_BAND[0] <= typical <= GRAVITY_MEAN_BAND[1]:
            gravity.append(name)
        elif (
            steady
            and long_enough
            and G_UNIT_MEAN_BAND[0] <= typical <= G_UNIT_MEAN_BAND[1]
            and m.max() < 16.0
        ):
            in_g.append(name)
    if gravity:
        rep.add(
            "imu_acc",
            "acceleration is steadily about 9.8 m/s² ("
            + ", ".join(gravity)
            + "): gravity appears to be left in; imu_acc must be free acceleration in the "
            "world frame with gravity removed, m/s²",
        )
    if in_g:
        rep.add(
            "imu_acc",
            "values look like units of g with gravity left in (steadily about 1, "
            + ", ".join(in_g)
            + "); expected free acceleration in m/s²: multiply by 9.81 "
            "and remove gravity",
        )


def _check_cells(cells: np.ndarray, ok: np.ndarray, rep: Report) -> None:
    bad_area = ok & (cells[:, 2] <= 0)
    if bad_area.any():
        rep.add(
            "insole_cells",
            f"{int(bad_area.sum())} cell(s) with area ≤ 0 (rows "
            + ", ".join(str(i) for i in np.flatnonzero(bad_area)[:10])
            + "); the third column is the cell area in m²",
        )
    far = ok & (np.abs(cells[:, :2]) > COP_LIMIT_M).any(axis=1)
    if far.any():
        rep.add(
            "insole_cells",
            f"{int(far.sum())} cell(s) placed beyond ±{COP_LIMIT_M:g} m "
            "(rows "
            + ", ".join(str(i) for i in np.flatnonzero(far)[:10])
            + "); cell x, y are metres in the insole frame",
        )
