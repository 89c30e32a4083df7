"""The RESULT's per-frame arrays of a long session, held in a temporary file instead of memory.

`ResultSpill` is a rollout sink (`sink(first frame, arrays)`): each chunk goes to an anonymous
temporary file with a plain write, so the finished frames sit in the file cache, outside the
process's resident memory. An array with a joint axis (T, J, C) is stored joint by joint (J
blocks of T × C), so reading one joint's series (what the gait analysis does) touches that
joint's pages only. `arrays()` maps the file read-only and gives one array per name
written; reading them makes their pages resident, and `release` hands the pages of an array
(or a stretch of its rows) back, so a consumer that reads a stretch at a time (the archive
writer, `Result.save`) keeps only a stretch resident. The data stays in the file: a released
page is read back when touched again.
"""

from __future__ import annotations

import mmap
import tempfile
from collections.abc import Iterator, Mapping

import numpy as np

from services.result import FRAME_SHAPES

DTYPE = np.dtype(np.float32)


class ResultSpill:
    """Per-frame float32 arrays of `num_frames` frames (FRAME_SHAPES, by name) in one anonymous
    temporary file, each array at a page-aligned offset, one of shape (T, J, C) as J blocks
    (T, C); written chunk by chunk (`__call__`, any order, rewrites allowed), read through a
    read-only memory map (`arrays`: (T, J, C) views of the blocks)."""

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
            if np.ndim(value) == 0:  # (ascontiguousarray would make it one frame)
                raise ValueError(f"{name} chunk is a scalar; give frames × "
                                 f"{self.shapes[name]}")
            data = np.ascontiguousarray(value, dtype=DTYPE)
            n = data.shape[0]
            if data.shape[1:] != self.shapes[name] or not 0 <= start <= self.num_frames - n:
                raise ValueError(f"{name} chunk of shape {data.shape} at frame {start} does not "
                                 f"fit {(self.num_frames, *self.shapes[name])}")
            if len(self.shapes[name]) == 2:  # (n, J, C): each joint's rows into its block
                block = self.num_frames * self._row_bytes(name) // self.shapes[name][0]
                for j in range(self.shapes[name][0]):
                    self._file.seek(self.offsets[name] + j * block
                                    + start * data.shape[2] * DTYPE.itemsize)
                    self._file.write(np.ascontiguousarray(data[:, j]).tobytes())
            else:
                self._file.seek(self.offsets[name] + start * self._row_bytes(name))
                self._file.write(data.tobytes())
            self.written.add(name)
        self._file.flush()

    def arrays(self) -> dict[str, np.ndarray]:
        """The arrays written so far, by name: read-only views of the file's memory map
        (later writes show through them)."""
        if self._map is None:
            self._map = mmap.mmap(self._file.fileno(), self.size, access=mmap.ACCESS_READ)
        return {name: self._view(name) for name in self.shapes if name in self.written}

    def _view(self, name: str) -> np.ndarray:
        shape = self.shapes[name]
        flat = np.frombuffer(self._map, DTYPE, self.num_frames * int(np.prod(shape)),
                             self.offsets[name])
        if len(shape) == 2:
            return flat.reshape(shape[0], self.num_frames, shape[1]).transpose(1, 0, 2)
        return flat.reshape(self.num_frames, *shape)


def release(array: np.ndarray) -> None:
    """Hand back the resident pages under `array` when it is a view of a ResultSpill's memory
    map: the whole pages from its first element's to its last's (for a view that skips,
    also those of the elements between, which are read back when touched); any other array
    is left as it is."""
    m = _mapping_of(array)
    if m is None or array.size == 0 or not hasattr(mmap, "MADV_DONTNEED"):
        return  # (no madvise on this platform: the pages stay until unmapped)
    lo = hi = array.ctypes.data - np.frombuffer(m, np.uint8, 1).ctypes.data
    for n, stride in zip(array.shape, array.strides, strict=True):
        lo, hi = (lo + (n - 1) * stride, hi) if stride < 0 else (lo, hi + (n - 1) * stride)
    first = -(-lo // mmap.PAGESIZE) * mmap.PAGESIZE
    last = (hi + array.itemsize) // mmap.PAGESIZE * mmap.PAGESIZE
    if last > first:
        m.madvise(mmap.MADV_DONTNEED, first, last - first)


def row_chunks(array: np.ndarray, rows: int = 3600) -> Iterator[np.ndarray]:
    """`array` a stretch of `rows` rows at a time, each released once the caller moves on
    (a whole-array reduction over a spilled array without making it resident)."""
    for a in range(0, array.shape[0], rows):
        yield array[a : a + rows]
        release(array[a : a + rows])


def _mapping_of(array: np.ndarray) -> mmap.mmap | None:
    """The memory map under `array`'s chain of views, if any."""
    base = array
    while isinstance(base, np.ndarray):
        base = base.base
    if isinstance(base, memoryview):  # np.frombuffer's base: a view of the map
        base = base.obj
    return base if isinstance(base, mmap.mmap) and not base.closed else None
