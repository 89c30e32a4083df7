"""Session format v1: the checks of the metadata (subject, rate, devices, notes), each problem
named by field (part of `services.sensors.validation.validate`)."""

from __future__ import annotations

from typing import Any

from pydantic import ValidationError

from services.sensors.schema import (
    AGE_RANGE_Y,
    FOOT_LENGTH_RANGE_M,
    FORMAT_VERSION,
    HEIGHT_RANGE_M,
    LB_PER_KG,
    MASS_RANGE_KG,
    META_KEYS,
    SAMPLE_RATE_RANGE_HZ,
    SUBJECT_KEYS,
    Report,
    SessionMeta,
    did_you_mean,
    is_number,
    parse_devices,
)


def check_meta(meta: dict | None, rep: Report) -> float | None:
    """Check the metadata; returns a usable sample_rate_hz or None."""
    if meta is None:
        rep.add(
            "meta.subject",
            "missing: the file has no metadata; the subject's height_m (m) "
            "and mass_kg (kg) are required",
        )
        return None
    if not isinstance(meta, dict):
        rep.add("meta", f"must be a JSON object, got {type(meta).__name__}")
        return None
    _unknown_fields(meta, META_KEYS, "meta", "unknown metadata field", rep,
                    f"; format v1 has {', '.join(META_KEYS)} (free text goes in notes)")
    _check_subject(meta.get("subject"), rep)
    rate = meta.get("sample_rate_hz")
    lo, hi = SAMPLE_RATE_RANGE_HZ
    if rate is not None and not is_number(rate):
        rep.add("meta.sample_rate_hz", f"must be a number of samples per second, got {rate!r}")
        rate = None
    elif rate is not None and not lo <= rate <= hi:
        rep.add("meta.sample_rate_hz", f"{rate:g} Hz is outside the supported {lo:g}–{hi:g} Hz")
        rate = None
    if "devices" in meta:
        _, errors = parse_devices(meta["devices"])
        for name, msg in errors:
            rep.add(f"meta.devices.{name}" if name else "meta.devices", msg)
    if "notes" in meta and not isinstance(meta["notes"], str):
        rep.add("meta.notes", "must be text")
    if "format_version" in meta and str(meta["format_version"]) != FORMAT_VERSION:
        rep.add(
            "meta.format_version",
            f"{meta['format_version']!r} is not supported; this "
            f"platform reads format version {FORMAT_VERSION!r}",
        )
    if not rep.has("meta"):  # the models must accept what passed; report anything left
        try:
            SessionMeta.model_validate(meta)
        except ValidationError as err:
            for e in err.errors():
                rep.add("meta." + ".".join(str(x) for x in e["loc"]), e["msg"])
    return float(rate) if rate is not None else None


def _unknown_fields(obj: dict, known: tuple[str, ...], field: str, what: str, rep: Report,
                    listing: str) -> None:
    """Each key of `obj` that is not `known`, reported at `field`.<key> as `what`, a guess at
    the key meant, and `listing` (what is known)."""
    for key in obj:
        if key not in known:
            rep.add(f"{field}.{key}", what + did_you_mean(str(key), known) + listing)


def _check_subject(subject: Any, rep: Report) -> None:
    if subject is None:
        rep.add("meta.subject", "missing: the subject's height_m (m) and mass_kg (kg) are required")
        return
    if not isinstance(subject, dict):
        rep.add("meta.subject", "must be an object with height_m (m) and mass_kg (kg)")
        return
    _unknown_fields(subject, SUBJECT_KEYS, "meta.subject", "unknown subject field", rep,
                    f"; known: {', '.join(SUBJECT_KEYS)}")
    checks = (
        ("height_m", "m", HEIGHT_RANGE_M, True, "height in metres"),
        ("mass_kg", "kg", MASS_RANGE_KG, True, "body mass in kilograms"),
        ("age", "years", AGE_RANGE_Y, False, "age in years"),
        ("foot_length_m", "m", FOOT_LENGTH_RANGE_M, False, "foot length in metres"),
    )
    for key, unit, (lo, hi), required, what in checks:
        v = subject.get(key)
        if v is None:
            if required:
                rep.add(f"meta.subject.{key}", f"missing: the subject's {what} is required")
        elif not is_number(v):
            rep.add(f"meta.subject.{key}", f"must be a number ({what}), got {v!r}")
        elif not lo <= v <= hi:
            rep.add(
                f"meta.subject.{key}",
                f"{v:g} {unit} is implausible; expected {what} between {lo:g} and {hi:g} {unit}"
                + _unit_hint(key, v),
            )
    sex = subject.get("sex")
    if sex is not None and not isinstance(sex, str):
        rep.add("meta.subject.sex", f"must be text, got {sex!r}")


def _unit_hint(key: str, v: float) -> str:
    """A guess at the unit mix-up behind an implausible height or mass."""
    if key == "height_m" and HEIGHT_RANGE_M[0] <= v / 100 <= HEIGHT_RANGE_M[1]:
        return f" — {v:g} looks like centimetres ({v / 100:g} m)"
    if key == "mass_kg" and v > MASS_RANGE_KG[1] and v / LB_PER_KG <= MASS_RANGE_KG[1]:
        return f" — if {v:g} is in pounds, that is {v / LB_PER_KG:.1f} kg"
    return ""


