"""Per-frame results go to the store in chunks, a batch of chunks per flush, and read back
exactly; storing again replaces them."""

from __future__ import annotations

import numpy as np
import pytest
from sqlalchemy import create_engine, func, select
from sqlalchemy.orm import Session

from services.store.frames import layout, read_frames, replace_frames
from services.store.models import Base, RunFrames


def _arrays(T: int, seed: int = 0) -> dict[str, np.ndarray]:
    rng = np.random.default_rng(seed)
    return {"root_pos": rng.normal(size=(T, 3)).astype(np.float32),
            "joint_quat": rng.normal(size=(T, 24, 4)).astype(np.float32),
            "source": (rng.random(T) > 0.9).astype(np.float32)}


def test_frames_are_written_in_batches_and_read_back() -> None:
    engine = create_engine("sqlite://")
    Base.metadata.create_all(engine, tables=[RunFrames.__table__])
    a = _arrays(1050)
    with Session(engine) as db:
        assert replace_frames(db, 7, a, chunk=100, batch=3) == 11
        assert len(db.identity_map) == 0  # each flushed batch is let go
        assert db.scalar(select(func.count()).select_from(RunFrames)) == 11
        back = read_frames(db, 7, layout(a), 0, 1050)
        assert all(np.array_equal(back[k], a[k]) for k in a)
        part = read_frames(db, 7, layout(a), 95, 412)
        assert np.array_equal(part["joint_quat"], a["joint_quat"][95:412])
        b = _arrays(250, seed=1)
        assert replace_frames(db, 7, b, chunk=100) == 3  # replaces, never adds
        assert db.scalar(select(func.count()).select_from(RunFrames)) == 3
        assert np.array_equal(read_frames(db, 7, layout(b), 0, 250)["root_pos"], b["root_pos"])
        with pytest.raises(ValueError, match="batch=0"):
            replace_frames(db, 7, b, batch=0)


def test_a_spilled_results_views_are_stored_as_they_are_and_handed_back(monkeypatch) -> None:
    """The RESULT spill's read-only, joint-by-joint views go in without a whole copy, and each
    flushed batch's rows are handed back to the spill."""
    from services.result.spill import ResultSpill
    from services.store import frames as store_frames

    T = 1050
    spill = ResultSpill(T)
    a = _arrays(T)
    spill(0, a)
    views = spill.arrays()
    assert not views["joint_quat"].flags.c_contiguous and not views["root_pos"].flags.writeable
    released: list[int] = []
    monkeypatch.setattr(store_frames, "release", lambda x: released.append(x.shape[0]))
    engine = create_engine("sqlite://")
    Base.metadata.create_all(engine, tables=[RunFrames.__table__])
    with Session(engine) as db:
        assert replace_frames(db, 3, views, chunk=100, batch=4) == 11
        back = read_frames(db, 3, layout(views), 0, T)
    assert all(np.array_equal(back[k], a[k]) for k in a)
    assert released == [400] * 3 + [400] * 3 + [250] * 3  # three batches × three arrays
