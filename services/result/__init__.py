"""The RESULT contract: what one processing of a session produces, and its file, result.npz.

`Result` is the one typed object every consumer uses: the rollout and the pipeline build it,
the worker stores it (blob + frame rows), the render stage, the CLI, the API's series and
exports read it. It is also a read-only Mapping from array name to array, so the analysis
functions that take "the RESULT arrays" take it directly. The file is a compressed numpy
archive with one array per name (no pickles); `save` writes it atomically and `load` checks it.
"""

from __future__ import annotations

import io
import zipfile
from collections.abc import Iterator, Mapping
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import IO, Any

import numpy as np

RESULT_NAME = "result.npz"  # the run artifact's name in the store and the API
# per-frame arrays, T rows each: root_pos T×3 (m, world), joint_quat T×24×4 (local w,x,y,z; the
# root's global), joint_pos T×24×3 (m, world), torque T×23×3 (N·m), grf T×2×3 (N per foot),
# contact T×2 (0/1), source T (0 simulated, 1 recovered by the kinematic estimate)
FRAME_FIELDS = ("root_pos", "joint_quat", "joint_pos", "torque", "grf", "contact", "source")
FRAME_SHAPES: dict[str, tuple[int, ...]] = {  # their trailing shapes, by name
    "root_pos": (3,), "joint_quat": (24, 4), "joint_pos": (24, 3), "torque": (23, 3),
    "grf": (2, 3), "contact": (2,), "source": ()}
REQUIRED = ("fps", "root_pos", "joint_quat", "joint_pos")
SCALARS = ("fps", "subject_height_m", "subject_mass_kg")


@dataclass(frozen=True)
class SubjectSize:
    """The subject as the results need it (gait analysis, exports, reports): height and mass,
    each None where unknown. Without the height the exports estimate it from the joints;
    joint moments and GRF in % body weight need the mass."""

    height_m: float | None = None
    mass_kg: float | None = None

    def __post_init__(self) -> None:
        for name in ("height_m", "mass_kg"):
            v = getattr(self, name)
            if v is None:
                continue
            if not (isinstance(v, int | float | np.number) and np.isfinite(v) and v > 0):
                raise ValueError(f"subject {name}={v!r} must be a positive number or None")
            object.__setattr__(self, name, float(v))

    @classmethod
    def given(cls, subject: SubjectSize | None) -> SubjectSize:
        """`subject` itself, or an unknown one for None; anything else is a TypeError (the
        output side takes this one type, not mappings or other objects)."""
        if subject is None:
            return cls()
        if not isinstance(subject, SubjectSize):
            raise TypeError(f"subject must be a SubjectSize or None, not {type(subject).__name__}")
        return subject


class ResultInvalid(ValueError):  # noqa: N818 (the name is the contract, as SessionInvalid)
    """A RESULT that is missing arrays, not numeric or not one row per frame."""


@dataclass(frozen=True, eq=False)
class Result(Mapping[str, np.ndarray]):
    """The arrays of one run, as written (dtypes kept: float32 frames, float64 scalars).

    fps, subject_height_m and subject_mass_kg are 0-d arrays; `extra` holds further 0-d
    diagnostics the stages add (e.g. the QP base's qp_control_s), kept as written. The
    per-frame arrays of a processed run are read-only views of a temporary file
    (services.result.spill), resident only where read.
    """

    fps: np.ndarray
    root_pos: np.ndarray
    joint_quat: np.ndarray
    joint_pos: np.ndarray
    torque: np.ndarray | None = None
    grf: np.ndarray | None = None
    contact: np.ndarray | None = None
    source: np.ndarray | None = None
    subject_height_m: np.ndarray | None = None
    subject_mass_kg: np.ndarray | None = None
    extra: dict[str, np.ndarray] = field(default_factory=dict)

    # --- the Mapping view: array name -> array, the present ones only
    def __getitem__(self, name: str) -> np.ndarray:
        if name in _NAMES:
            value = getattr(self, name)
            if value is not None:
                return value
        elif name in self.extra:
            return self.extra[name]
        raise KeyError(name)

    def __iter__(self) -> Iterator[str]:
        yield from (n for n in _NAMES if getattr(self, n) is not None)
        yield from self.extra

    def __len__(self) -> int:
        return sum(1 for _ in self)

    # --- typed views
    @property
    def rate_hz(self) -> float:
        return float(np.ravel(self.fps)[0])

    @property
    def num_frames(self) -> int:
        return int(self.root_pos.shape[0])

    @property
    def height_m(self) -> float | None:
        return None if self.subject_height_m is None else float(np.ravel(self.subject_height_m)[0])

    @property
    def mass_kg(self) -> float | None:
        return None if self.subject_mass_kg is None else float(np.ravel(self.subject_mass_kg)[0])

    @property
    def subject(self) -> SubjectSize:
        """The subject's height and mass the RESULT carries (each None when absent)."""
        return SubjectSize(self.height_m, self.mass_kg)

    def frames(self) -> dict[str, np.ndarray]:
        """The per-frame arrays present, float32 (what the store keeps), as they are held:
        views of a spilled RESULT are not copied (the store takes them a chunk of rows at a
        time)."""
        return {n: self[n] if self[n].dtype == np.float32 else self[n].astype(np.float32)
                for n in FRAME_FIELDS if n in self}

    # --- building, checking, the file
    @classmethod
    def from_arrays(cls, arrays: Mapping[str, Any]) -> Result:
        """A checked Result from arrays by name (a pipeline's, or an archive's); raises
        ResultInvalid naming what is wrong."""
        missing = [k for k in REQUIRED if k not in arrays]
        if missing:
            raise ResultInvalid("lacks the RESULT arrays " + ", ".join(missing)
                                + " (write it with `grip process`)")
        known = {n: np.asarray(arrays[n]) for n in _NAMES if n in arrays}
        extra = {k: np.asarray(v) for k, v in arrays.items() if k not in _NAMES}
        result = cls(**known, extra=extra)
        result.check()
        return result

    def check(self) -> None:
        """Raise ResultInvalid unless every array is numeric, the scalars are single finite
        numbers and every per-frame array has one row per frame."""
        for name in self:
            if not np.issubdtype(self[name].dtype, np.number):
                raise ResultInvalid(f"result array {name!r} is not numeric ({self[name].dtype})")
        for name in SCALARS:
            if name in self and (self[name].size != 1 or not np.isfinite(self[name]).all()):
                raise ResultInvalid(f"result array {name!r} must be one finite number")
        if not self.rate_hz > 0:
            raise ResultInvalid(f"fps={self.rate_hz} must be positive")
        frames = None
        for name in (n for n in FRAME_FIELDS if n in self):
            arr = self[name]
            if arr.ndim == 0:
                raise ResultInvalid(f"result array {name!r} is a scalar; "
                                    "expected one row per frame")
            if frames is None:
                frames = arr.shape[0]
            elif arr.shape[0] != frames:
                raise ResultInvalid(f"result array {name!r} has {arr.shape[0]} frames; "
                                    f"the others have {frames}")

    def save(self, path: Path) -> Path:
        """Write the archive to `path` atomically; returns the path."""
        from services.atomic import atomic_write

        return atomic_write(Path(path), lambda f: write_archive(f, self))

    @classmethod
    def load(cls, source: Path | bytes) -> Result:
        """A checked Result from an archive file or its bytes; raises ResultInvalid (naming
        the file) when it is missing, not an archive or breaks the contract."""
        where = "the result archive" if isinstance(source, bytes) else str(source)
        if not isinstance(source, bytes) and not Path(source).is_file():
            raise ResultInvalid(f"{where}: no such file")
        try:
            with np.load(io.BytesIO(source) if isinstance(source, bytes) else source,
                         allow_pickle=False) as z:
                arrays = {k: z[k] for k in z.files}
        except (OSError, ValueError, zipfile.BadZipFile) as e:
            raise ResultInvalid(f"{where}: not a RESULT.npz archive ({e})") from None
        try:
            return cls.from_arrays(arrays)
        except ResultInvalid as e:
            raise ResultInvalid(f"{where}: {e}") from None


_NAMES = tuple(f.name for f in fields(Result) if f.name != "extra")
CHUNK_BYTES = 4 << 20  # what the archive writer reads of an array at a time


def write_archive(f: IO[bytes], arrays: Mapping[str, np.ndarray]) -> None:
    """The arrays as a compressed numpy archive (what np.savez_compressed writes), each
    streamed CHUNK_BYTES of rows at a time; the rows written are released where they are a
    ResultSpill's memory map, so a spilled RESULT is never resident whole."""
    from services.result.spill import row_chunks

    with zipfile.ZipFile(f, mode="w", compression=zipfile.ZIP_DEFLATED, allowZip64=True) as z:
        for name, value in arrays.items():
            arr = np.asanyarray(value)
            with z.open(f"{name}.npy", "w", force_zip64=True) as member:
                if arr.ndim == 0 or arr.dtype.hasobject:
                    np.lib.format.write_array(member, arr, allow_pickle=False)
                    continue
                header = np.lib.format.header_data_from_array_1_0(arr)
                header["fortran_order"] = False  # the rows are written in C order
                np.lib.format.write_array_header_1_0(member, header)
                row = arr.itemsize * int(np.prod(arr.shape[1:], dtype=np.int64))
                rows = max(1, CHUNK_BYTES // max(1, row))
                for chunk in row_chunks(arr, rows):
                    member.write(np.ascontiguousarray(chunk).data.cast("B"))
