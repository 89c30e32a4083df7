"""Per-frame results of a run, stored as chunks of float32 arrays (RunFrames rows)."""

from __future__ import annotations

import numpy as np
from sqlalchemy import delete, select
from sqlalchemy.orm import Session

from services.result.spill import release
from services.store.models import RunFrames

CHUNK_FRAMES = 300  # 5 s at 60 Hz
FLUSH_CHUNKS = 12  # a minute of chunks per flush


def layout(arrays: dict[str, np.ndarray]) -> dict[str, list[int]]:
    """Trailing shape of each stored field (what decoding needs)."""
    return {name: list(arr.shape[1:]) for name, arr in arrays.items()}


def replace_frames(db: Session, run_id: int, arrays: dict[str, np.ndarray],
                   chunk: int = CHUNK_FRAMES, batch: int = FLUSH_CHUNKS) -> int:
    """Store `arrays` as the run's frames, replacing any earlier ones; returns chunk count.

    Deleting first (in the caller's transaction) makes a re-delivered run idempotent, and the
    (run, chunk) unique constraint guarantees no frame is ever stored twice. The chunks are
    written `batch` at a time, each batch flushed and let go, so a long run's rows are never
    all in memory at once.
    """
    if chunk < 1 or batch < 1:
        raise ValueError(f"chunk={chunk} and batch={batch} must be positive")
    frames = next(iter(arrays.values())).shape[0] if arrays else 0
    db.execute(delete(RunFrames).where(RunFrames.run_id == run_id))
    starts = range(0, frames, chunk)
    for first in range(0, len(starts), batch):
        rows = []
        for index in range(first, min(first + batch, len(starts))):
            start = starts[index]
            stop = min(start + chunk, frames)
            rows.append(RunFrames(run_id=run_id, chunk_index=index, start_frame=start,
                                  num_frames=stop - start,
                                  **{n: a[start:stop].tobytes() for n, a in arrays.items()}))
        db.add_all(rows)
        db.flush()
        for row in rows:
            db.expunge(row)
        span = slice(starts[first], min(starts[first] + batch * chunk, frames))
        for a in arrays.values():  # a spilled RESULT's pages of this batch go back
            release(a[span])
    return len(starts)


def read_frames(db: Session, run_id: int, field_layout: dict[str, list[int]], start: int,
                stop: int) -> dict[str, np.ndarray]:
    """Frames [start, stop) of a run, by field (float32, frames × trailing shape)."""
    if start < 0 or stop < start:
        raise ValueError(f"frame range [{start}, {stop}) is empty or negative")
    chunks = db.scalars(
        select(RunFrames).where(RunFrames.run_id == run_id,
                                RunFrames.start_frame < stop,
                                RunFrames.start_frame + RunFrames.num_frames > start)
        .order_by(RunFrames.chunk_index)
    ).all()
    out: dict[str, np.ndarray] = {}
    for name, trailing in field_layout.items():
        pieces = []
        for c in chunks:
            data = getattr(c, name)
            if data is None:
                continue
            arr = np.frombuffer(data, dtype=np.float32).reshape(c.num_frames, *trailing)
            lo, hi = max(start, c.start_frame), min(stop, c.start_frame + c.num_frames)
            pieces.append(arr[lo - c.start_frame:hi - c.start_frame])
        out[name] = (np.concatenate(pieces) if pieces
                     else np.zeros((0, *trailing), dtype=np.float32))
    return out
