"""The RESULT's per-frame arrays of a long session, held in a temporary file instead of memory.

`ResultSpill` is a rollout sink (`sink(first frame, arrays)`): each chunk goes to an anonymous
temporary file with a plain write, so the finished frames sit in the file cache, outside the
process's resident memory. `arrays()` maps the file read-only and gives one array per name
written; reading them makes their pages resident, and `release` hands the pages of an array
(or a stretch of its rows) back, so a consumer that reads a stretch at a time (the archive
writer, `Result.save`) keeps only a stretch resident. The data stays in the file: a released
page is read back when touched again.
"""

from __future__ import annotations

import mmap
import tempfile
from collections.abc import Mapping

import numpy as np

from services.result import FRAME_SHAPES

DTYPE = np.dtype(np.float32)


class ResultSpill:
    """Per-frame float32 arrays of `num_frames` frames (FRAME_SHAPES, by name) in one anonymous
    temporary file, each array at a page-aligned offset; written chunk by chunk (`__call__`,
    any order, rewrites allowed), read through a read-only memory map (`arrays`)."""

    def __init__(self, num_frames: int, shapes: Mapping[str, tuple[int, ...]] = FRAME_SHAPES
                 ) -> None:
        if num_frames < 1:
            raise ValueError(f"num_frames={num_frames} must be positive")
        self.num_frames = num_frames
        self.shapes = dict(shapes)
        self.offsets: dict[str, int] = {}
        end = 0
        for name in self.shapes:
            self.offsets[name] = end
            size = num_frames * self._row_bytes(name)
            end += -(-size // mmap.PAGESIZE) * mmap.PAGESIZE  # the next one page-aligned
        self.size = end
        self.written: set[str] = set()
        self._file = tempfile.TemporaryFile()  # noqa: SIM115 (removed when it is collected)
        self._file.truncate(self.size)
        self._map: mmap.mmap | None = None

    def _row_bytes(self, name: str) -> int:
        return int(np.prod(self.shapes[name], dtype=np.int64)) * DTYPE.itemsize

    def __call__(self, start: int, chunk: Mapping[str, np.ndarray]) -> None:
        """Write frames start … start + len of each array in `chunk` (float32 on disk)."""
        for name, value in chunk.items():
            if name not in self.shapes:
                raise ValueError(f"{name!r} is not a per-frame RESULT array "
                                 f"({', '.join(self.shapes)})")
            data = np.ascontiguousarray(value, dtype=DTYPE)
            n = data.shape[0] if data.ndim else 0
            if data.shape[1:] != self.shapes[name] or not 0 <= start <= self.num_frames - n:
                raise ValueError(f"{name} chunk of shape {data.shape} at frame {start} does not "
                                 f"fit ({self.num_frames}, {self.shapes[name]})")
            self._file.seek(self.offsets[name] + start * self._row_bytes(name))
            self._file.write(data.tobytes())
            self.written.add(name)
        self._file.flush()

    def arrays(self) -> dict[str, np.ndarray]:
        """The arrays written so far, by name: read-only views of the file's memory map
        (later writes show through them)."""
        if self._map is None:
            self._map = mmap.mmap(self._file.fileno(), self.size, access=mmap.ACCESS_READ)
        return {name: np.frombuffer(self._map, DTYPE, self.num_frames * int(np.prod(shape)),
                                    self.offsets[name]).reshape(self.num_frames, *shape)
                for name, shape in self.shapes.items() if name in self.written}


def release(array: np.ndarray) -> None:
    """Hand back the resident pages of `array` when it is a contiguous stretch of a
    ResultSpill's memory map (whole pages inside it only); any other array is left as it is."""
    m = _mapping_of(array)
    if m is None or array.size == 0 or not array.flags.c_contiguous:
        return
    start = array.ctypes.data - np.frombuffer(m, np.uint8, 1).ctypes.data
    first = -(-start // mmap.PAGESIZE) * mmap.PAGESIZE
    last = (start + array.nbytes) // mmap.PAGESIZE * mmap.PAGESIZE
    if last > first:
        m.madvise(mmap.MADV_DONTNEED, first, last - first)


def _mapping_of(array: np.ndarray) -> mmap.mmap | None:
    """The memory map under `array`'s chain of views, if any."""
    base = array
    while isinstance(base, np.ndarray):
        base = base.base
    if isinstance(base, memoryview):  # np.frombuffer's base: a view of the map
        base = base.obj
    return base if isinstance(base, mmap.mmap) and not base.closed else None
