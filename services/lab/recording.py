"""What a lab file holds once read: markers, force plates, events and the lab model's outputs,
in our world (z up, m, N, s from the first marker frame).

Units and axes: marker units from the file (mm, cm, m: UNIT_M); the vertical axis from the file
(C3D POINT:Y_SCREEN, OpenSim: y) or, failing that, from the markers (pelvis above heels:
readers.detect_up); the data is turned into our world (x forward, y left, z up, right-handed)
by an axis permutation (services.formats.axes.up_rotation). Events are (t, side, IC / TO).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from services.formats.axes import FormatError

IC, TO = 0, 1

# a lab file that cannot be turned into a session: the file formats' error, so that one
# `except` covers a file that does not parse and one that parses but cannot be imported
LabImportError = FormatError


@dataclass
class Plate:
    """One force plate in our world: force on the subject (N, 3) N and CoP (N, 3) m at `rate`,
    sample 0 at the first marker frame; corners (4, 3) m when the file gives them; side 0 / 1
    when the file assigns the plate to the left / right foot (else found from the markers)."""

    force: np.ndarray
    cop: np.ndarray
    rate: float
    corners: np.ndarray | None = None
    name: str = ""
    side: int | None = None


@dataclass
class LabRecording:
    """What a lab file holds, in our world (z up, m, N, s from the first marker frame)."""

    rate: float
    markers: dict[str, np.ndarray]
    plates: list[Plate] = field(default_factory=list)
    events: list[tuple[float, int, int]] = field(default_factory=list)  # (t, side, IC/TO)
    height_m: float | None = None
    mass_kg: float | None = None
    outputs: dict[str, np.ndarray] = field(default_factory=dict)  # lab model points (raw)
    parameters: dict[str, float] = field(default_factory=dict)  # C3D PROCESSING values
    moment_scale: float = 1.0  # lab moments × this = N·m/kg
    marker_set_hint: str = ""
    source: str = ""
    up: str = "z"
    t0: float = 0.0  # the first marker frame's time on the file's own clock, s
    warnings: list[str] = field(default_factory=list)  # what the reader settled from the data

    @property
    def num_frames(self) -> int:
        return next(iter(self.markers.values())).shape[0] if self.markers else 0
