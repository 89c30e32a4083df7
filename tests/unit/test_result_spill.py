"""The RESULT's per-frame arrays in a temporary file (services.result.spill): chunks written in
any order read back exactly, bad chunks are refused by name, released pages leave resident
memory, and the archive writer streams a spilled RESULT a chunk at a time into the archive
np.savez_compressed writes."""

from __future__ import annotations

import io
import zipfile
from pathlib import Path

import numpy as np
import pytest

import services.result as result_module
from services.result import FRAME_FIELDS, FRAME_SHAPES, Result
from services.result import spill as result_spill
from services.result.spill import ResultSpill, release


def _chunk(rng: np.random.Generator, n: int) -> dict[str, np.ndarray]:
    return {k: rng.standard_normal((n, *shape)) for k, shape in FRAME_SHAPES.items()}


def test_the_shapes_are_the_rollouts_and_the_contracts() -> None:
    from services.dynamics.rollout import FRAME_SHAPES as ROLLOUT_SHAPES

    assert FRAME_SHAPES == ROLLOUT_SHAPES and tuple(FRAME_SHAPES) == FRAME_FIELDS


def test_chunks_in_any_order_read_back_as_float32() -> None:
    rng = np.random.default_rng(0)
    whole = _chunk(rng, 250)
    spill = ResultSpill(250)
    spill(100, {k: v[100:] for k, v in whole.items()})
    spill(0, {k: v[:100] for k, v in whole.items() if k != "torque"})
    assert set(spill.arrays()) == set(FRAME_SHAPES)  # torque's later rows were written
    spill(0, {"torque": whole["torque"][:100]})
    for k, v in spill.arrays().items():
        assert v.dtype == np.float32 and not v.flags.writeable
        assert np.array_equal(v, whole[k].astype(np.float32)), k
    only = ResultSpill(5)
    only(0, {"root_pos": np.ones((5, 3))})
    assert set(only.arrays()) == {"root_pos"}


def test_a_chunk_that_does_not_fit_is_named() -> None:
    spill = ResultSpill(10)
    with pytest.raises(ValueError, match="'speed' is not a per-frame RESULT array"):
        spill(0, {"speed": np.zeros(10)})
    with pytest.raises(ValueError, match=r"joint_pos chunk of shape \(4, 24, 3\) at frame 8"):
        spill(8, {"joint_pos": np.zeros((4, 24, 3))})
    with pytest.raises(ValueError, match=r"grf chunk of shape \(4, 3\)"):
        spill(0, {"grf": np.zeros((4, 3))})
    with pytest.raises(ValueError, match="source chunk is a scalar"):
        spill(10, {"source": np.float32(1.0)})
    with pytest.raises(ValueError, match="num_frames=0"):
        ResultSpill(0)


def test_an_array_with_no_rows_is_archived_as_numpy_writes_it() -> None:
    empty = {"joint_pos": np.zeros((0, 24, 3), np.float32), "fps": np.array(60.0)}
    buf = io.BytesIO()
    result_module.write_archive(buf, empty)
    back = np.load(io.BytesIO(buf.getvalue()))
    assert back["joint_pos"].shape == (0, 24, 3) and float(back["fps"]) == 60.0


def _resident_file_kib() -> int:
    """Resident pages of mapped files (RssFile), and of a tmpfs /tmp's (RssShmem)."""
    fields = {}
    for line in Path("/proc/self/status").read_text().splitlines():
        key, _, value = line.partition(":")
        if key in ("RssFile", "RssShmem"):
            fields[key] = int(value.split()[0])
    if "RssFile" not in fields:
        pytest.skip("no RssFile in /proc/self/status")
    return sum(fields.values())


@pytest.mark.skipif(not Path("/proc/self/status").exists(), reason="needs Linux /proc")
def test_released_pages_leave_resident_memory_and_read_back() -> None:
    frames = 40_000  # joint_quat: 15 MB
    spill = ResultSpill(frames)
    spill(0, {"joint_quat": np.full((frames, 24, 4), 0.5)})
    quat = spill.arrays()["joint_quat"]
    before = _resident_file_kib()
    assert float(quat.sum(dtype=np.float64)) == 0.5 * quat.size  # every page touched
    touched = _resident_file_kib()
    assert touched - before > 0.8 * quat.nbytes / 1024
    release(quat[: frames // 2])
    assert touched - _resident_file_kib() > 0.4 * quat.nbytes / 1024
    release(quat)
    assert _resident_file_kib() - before < 0.1 * quat.nbytes / 1024
    assert float(quat.sum(dtype=np.float64)) == 0.5 * quat.size  # the data stays in the file
    release(np.ones(1000))  # not a spill's: nothing to do


@pytest.mark.skipif(not Path("/proc/self/status").exists(), reason="needs Linux /proc")
def test_one_joints_series_is_read_without_the_others() -> None:
    frames = 40_000
    spill = ResultSpill(frames)
    spill(0, {"joint_quat": np.arange(frames * 96, dtype=np.float64).reshape(frames, 24, 4)})
    quat = spill.arrays()["joint_quat"]
    before = _resident_file_kib()
    knee = np.array(quat[:, 4])  # one joint of 24
    assert _resident_file_kib() - before < 2.5 / 24 * quat.nbytes / 1024
    assert np.array_equal(knee, (np.arange(frames)[:, None] * 96 + 16 + np.arange(4)))
    release(quat)


def test_the_archive_is_written_a_chunk_at_a_time(monkeypatch: pytest.MonkeyPatch) -> None:
    rng = np.random.default_rng(1)
    T = 1500  # source (4 B a frame) too spans chunks
    spill = ResultSpill(T)
    for a in range(0, T, 300):
        spill(a, _chunk(rng, min(300, T - a)))
    arrays = {"fps": np.array(60.0), **spill.arrays(), "subject_mass_kg": np.array(70.0)}
    r = Result.from_arrays(arrays)
    monkeypatch.setattr(result_module, "CHUNK_BYTES", 4096)
    released: list[tuple[int, int]] = []

    def spy(a: np.ndarray) -> None:
        assert a.nbytes <= 4096  # never more than a chunk of an array read at a time
        released.append((a.ctypes.data, a.nbytes))
        release(a)

    monkeypatch.setattr(result_spill, "release", spy)
    buf = io.BytesIO()
    result_module.write_archive(buf, r)
    for k in FRAME_FIELDS:  # each array handed back chunk by chunk, all of its rows
        start = r[k].ctypes.data
        mine = [n for p, n in released if start <= p < start + r[k].nbytes]
        assert len(mine) > 1 and sum(mine) == r[k].nbytes, k
    want = io.BytesIO()
    np.savez_compressed(want, **dict(r))
    got, ref = zipfile.ZipFile(buf), zipfile.ZipFile(want)
    assert got.namelist() == ref.namelist()
    assert all(got.read(n) == ref.read(n) for n in ref.namelist())  # the same .npy members
    back = Result.load(buf.getvalue())
    assert all(np.array_equal(back[k], r[k]) for k in r)
