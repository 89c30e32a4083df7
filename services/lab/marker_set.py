"""Marker sets: marker labels by role (left_asis, left_knee, …), with the lab model's joint
centres, parameters, angles and moments where it has them.

Marker names map to roles through the YAML files in services/sensors/marker_sets/ (users add
their own, or pass a path); `choose_marker_set` picks the shipped set that resolves the most
of a file's marker labels, the file's declared marker set name breaking ties.
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from services.analysis.events import SIDES
from services.lab.recording import LabImportError, LabRecording
from services.yaml_files import read_yaml

MARKER_SET_DIR = Path(__file__).resolve().parent / "marker_sets"


@dataclass(frozen=True)
class MarkerSet:
    """Marker labels by role; optional lab joint centres, parameters and model outputs."""

    name: str
    roles: dict[str, list[Any]]
    description: str = ""
    match: tuple[str, ...] = ()
    joint_centres: dict[str, list[Any]] = field(default_factory=dict)
    centre_of_mass: tuple[str, ...] = ()
    parameters: dict[str, str] = field(default_factory=dict)
    angles: dict[str, str] = field(default_factory=dict)
    moments: dict[str, str] = field(default_factory=dict)

    def resolve(self, markers: dict[str, np.ndarray], role: str,
                table: dict[str, list[Any]] | None = None) -> np.ndarray | None:
        """The role's trajectory (T, 3): its first candidate present in the file (a nested
        list: the mean of all its labels); None when none is."""
        for cand in (table if table is not None else self.roles).get(role, []):
            names = cand if isinstance(cand, list) else [cand]
            if all(n in markers and np.isfinite(markers[n]).any() for n in names):
                return np.mean([markers[n] for n in names], axis=0)
        return None


def load_marker_set(name_or_path: str | Path) -> MarkerSet:
    """A marker set by file path or by the name of a YAML file in marker_sets/."""
    p = Path(name_or_path)
    if not p.suffix:
        p = MARKER_SET_DIR / f"{name_or_path}.yaml"
    if not p.is_file():
        known = ", ".join(sorted(q.stem for q in MARKER_SET_DIR.glob("*.yaml")))
        raise LabImportError(f"marker set {name_or_path!r} not found (known: {known})")
    d = read_yaml(p, LabImportError, f"marker set {p}")
    if not isinstance(d, dict) or not isinstance(d.get("roles"), dict):
        raise LabImportError(f"marker set {p}: needs a 'roles' mapping of role → labels")
    return MarkerSet(
        name=str(d.get("name", p.stem)),
        roles={k: list(v) for k, v in d["roles"].items()},
        description=str(d.get("description", "")),
        match=tuple(str(m).lower() for m in d.get("match", [])),
        joint_centres={k: list(v) for k, v in (d.get("joint_centres") or {}).items()},
        centre_of_mass=tuple(d.get("centre_of_mass") or ()),
        parameters=dict(d.get("parameters") or {}),
        angles=dict(d.get("angles") or {}),
        moments=dict(d.get("moments") or {}),
    )


def marker_sets() -> list[MarkerSet]:
    """Every marker set shipped in marker_sets/."""
    return [load_marker_set(p) for p in sorted(MARKER_SET_DIR.glob("*.yaml"))]


PELVIS_ROLES = ("left_asis", "right_asis", "sacrum")
LEG_ROLES = tuple(f"{s}_{r}" for s in SIDES for r in ("knee", "ankle", "heel", "toe"))


def choose_marker_set(rec: LabRecording, name: str | Path | None = None) -> MarkerSet:
    """The named marker set, or the shipped one that resolves the most roles (the file's
    declared marker set name breaks ties)."""
    if name is not None:
        return load_marker_set(name)
    hint = re.sub(r"[\s\-_]", "", rec.marker_set_hint.lower())
    best, score = None, (-1, -1)
    for ms in marker_sets():
        found = sum(ms.resolve(rec.markers, r) is not None for r in ms.roles)
        named = int(any(re.sub(r"[\s\-_]", "", m) in hint for m in ms.match if hint))
        if (found, named) > score:
            best, score = ms, (found, named)
    if best is None or score[0] == 0:
        raise LabImportError("no marker set matches the file's marker labels; write a YAML "
                             f"in {MARKER_SET_DIR} and pass it with --marker-set")
    return best


def missing_markers_message(rec: LabRecording, ms: MarkerSet, missing: list[str]) -> str:
    """An error for roles the marker set cannot resolve: each role with the labels it looked
    for, the file's labels, and how to map them."""
    def labels(role: str) -> str:
        cands = ["+".join(c) if isinstance(c, list) else str(c) for c in ms.roles.get(role, [])]
        return f"{role} (looked for {' or '.join(cands) or 'nothing: not in the set'})"

    known = {n for cands in ms.roles.values() for c in cands
             for n in (c if isinstance(c, list) else [c])}
    unused = sorted(n for n in rec.markers if n not in known)
    shown = ", ".join(unused[:40]) + (f" … ({len(unused)} in all)" if len(unused) > 40 else "")
    return (f"{rec.source}: marker set {ms.name!r} cannot resolve " + "; ".join(
        labels(r) for r in missing) + " from the file's markers. The file's labels this set "
            f"does not use: {shown or 'none'}. "
            f"Copy a marker set from {MARKER_SET_DIR} (e.g. plug_in_gait.yaml), put the file's "
            "labels under these roles, and pass it with --marker-set FILE.yaml")
