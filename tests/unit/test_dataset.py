"""The synthetic dataset: valid session files with truth, deterministic, and the CLI."""

from __future__ import annotations

import json
import time
from datetime import datetime
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from services.body import rotations as rot
from services.body.skeleton import SENSOR_POINTS, SENSOR_SEGMENTS, Skeleton
from services.cli import app
from services.sensors.dataset import MANIFEST, sequence_seeds, synthesize
from services.sensors.format import load_and_validate, read_session
from services.signals import second_difference

TRUTH_SHAPES = {
    "truth_root_pos": (3,),
    "truth_joint_pos": (24, 3),
    "truth_joint_quat": (24, 4),
    "truth_contact": (2,),
    "truth_grf": (2,),
}


def _arrays(path: Path) -> dict[str, np.ndarray]:
    return read_session(path).arrays()


def _same_files(a: list[Path], b: list[Path]) -> None:
    assert [p.name for p in a] == [p.name for p in b]
    for pa, pb in zip(a, b, strict=True):
        sa, sb = read_session(pa), read_session(pb)
        assert sa.meta == sb.meta
        xa, xb = sa.arrays(), sb.arrays()
        assert xa.keys() == xb.keys()
        for k in xa:
            assert np.array_equal(xa[k], xb[k]), f"{pa.name}:{k}"


def test_files_are_valid_sessions_with_truth_and_a_manifest(tmp_path: Path) -> None:
    paths = synthesize(tmp_path, sequences=2, seconds=3, seed=11, workers=1, progress=False)
    assert [p.name for p in paths] == ["seq_00000.npz", "seq_00001.npz"]
    for p in paths:
        assert load_and_validate(p) == []
        s = read_session(p)
        T = s.num_frames
        assert T == 180 and abs(s.fps - 60.0) < 1e-9
        for key, shape in TRUTH_SHAPES.items():
            assert s.truth[key].shape == (T, *shape), key
        skel = Skeleton(s.meta.subject.height_m)
        pos, _ = skel.fk(s.truth["truth_joint_quat"], s.truth["truth_root_pos"])
        np.testing.assert_allclose(pos, s.truth["truth_joint_pos"], atol=1e-9)
        assert np.array_equal(s.insole_contact, s.truth["truth_contact"])
        assert not np.array_equal(s.insole_grf, s.truth["truth_grf"])  # noise is on
    m = json.loads((tmp_path / MANIFEST).read_text())
    assert m["seed"] == 11 and m["noise"] is True and m["sequences"] == 2
    assert m["generator"]["synth"] and len(m["generator"]["sources_sha256"]) == 64
    assert m["total_hours"] == pytest.approx(2 * 3 / 3600)
    assert datetime.fromisoformat(m["created"]).tzinfo is not None
    seeds = sequence_seeds(11, 2)
    assert [(f["motion_seed"], f["noise_seed"]) for f in m["files"]] == seeds
    assert [f["file"] for f in m["files"]] == [p.name for p in paths]


def test_without_noise_the_files_carry_the_exact_signals(tmp_path: Path) -> None:
    (path,) = synthesize(tmp_path, sequences=1, seconds=2, seed=4, noise=False, progress=False)
    s = read_session(path)
    assert np.array_equal(s.insole_grf, s.truth["truth_grf"])
    skel = Skeleton(s.meta.subject.height_m)
    _, glob = skel.fk(s.truth["truth_joint_quat"], s.truth["truth_root_pos"])
    err = rot.quat_geodesic(s.imu_ori, glob[:, list(SENSOR_SEGMENTS)])
    assert err.max() < 1e-9
    acc = second_difference(s.truth["truth_joint_pos"][:, list(SENSOR_POINTS)], 60.0)
    np.testing.assert_allclose(s.imu_acc, acc, atol=1e-9)
    assert json.loads((tmp_path / MANIFEST).read_text())["noise_model"] is None


def test_deterministic_in_the_seed_whatever_the_workers(tmp_path: Path) -> None:
    kw = {"sequences": 3, "seconds": 2.0, "progress": False}
    one = synthesize(tmp_path / "one", seed=5, workers=1, **kw)
    two = synthesize(tmp_path / "two", seed=5, workers=2, **kw)
    again = synthesize(tmp_path / "again", seed=5, workers=2, **kw)
    _same_files(one, two)
    _same_files(two, again)
    other = synthesize(tmp_path / "other", seed=6, workers=1, **kw)
    assert not np.array_equal(_arrays(one[0])["imu_acc"], _arrays(other[0])["imu_acc"])
    m1 = json.loads((tmp_path / "one" / MANIFEST).read_text())
    m2 = json.loads((tmp_path / "two" / MANIFEST).read_text())
    assert m1["files"] == m2["files"]


def test_rerun_into_the_same_folder_drops_the_old_files(tmp_path: Path) -> None:
    synthesize(tmp_path, sequences=3, seconds=1, seed=1, workers=1, progress=False)
    paths = synthesize(tmp_path, sequences=1, seconds=1, seed=2, workers=1, progress=False)
    assert sorted(p.name for p in tmp_path.glob("*.npz")) == [p.name for p in paths]


def test_bad_arguments_are_named(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match="sequences"):
        synthesize(tmp_path, sequences=0, seconds=2, seed=0)
    with pytest.raises(ValueError, match="seconds"):
        synthesize(tmp_path, sequences=1, seconds=0.5, seed=0)
    with pytest.raises(ValueError, match="seconds"):
        synthesize(tmp_path, sequences=1, seconds=3 * 3600, seed=0)
    with pytest.raises(ValueError, match="seed"):
        synthesize(tmp_path, sequences=1, seconds=2, seed=-1)
    with pytest.raises(ValueError, match="workers"):
        synthesize(tmp_path, sequences=1, seconds=2, seed=0, workers=0)
    assert not list(tmp_path.iterdir())


def test_cli_synth_then_validate(tmp_path: Path) -> None:
    runner = CliRunner()
    out = tmp_path / "synth"
    args = ["synth", "--out", str(out), "--sequences", "2", "--seconds", "3", "--seed", "1"]
    res = runner.invoke(app, args)
    assert res.exit_code == 0, res.output
    files = sorted(out.glob("seq_*.npz"))
    assert len(files) == 2
    for f in files:
        res = runner.invoke(app, ["validate", str(f)])
        assert res.exit_code == 0, res.output
        assert "valid" in res.output


@pytest.mark.slow
def test_throughput_meets_one_hour_in_ten_minutes(tmp_path: Path) -> None:
    start = time.perf_counter()
    synthesize(tmp_path, sequences=4, seconds=60, seed=0, progress=False)
    rate = 4 * 60 * 60 / (time.perf_counter() - start)
    assert rate >= 3600 * 60 / 600, f"{rate:.0f} frames/s"  # 1 h of 60 Hz motion in 10 min
