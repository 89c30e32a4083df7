"""`grip bench process` measures a session's processing in a fresh process: wall time, peak
RSS of that process alone, stage timings, and the RESULT it wrote."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from services.cli.bench_process import bench, run_child
from services.pipeline import RENDER_STAGE, stage_names


@pytest.mark.slow
def test_a_session_is_measured_in_its_own_process(synth_dir: Path, tmp_path: Path) -> None:
    session = sorted(synth_dir.glob("seq_*.npz"))[0]
    r = run_child(session, tmp_path / "result.npz", tmp_path / "report.json", timeout_s=600)
    assert set(r["stages_s"]) == set(stage_names()) - {RENDER_STAGE}
    assert r["wall_s"] > r["pipeline_s"] >= sum(r["stages_s"].values()) * 0.99
    assert 150 < r["peak_rss_mib"] < 4000  # torch and the models: this child's own heap
    assert r["cpu_s"] > 0 and r["frames"] == 360
    with np.load(tmp_path / "result.npz") as z:
        assert z["root_pos"].shape == (360, 3)


def test_bad_lengths_and_a_failing_child_are_named(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match="positive"):
        bench([1.0, 0.0], tmp_path)
    bad = tmp_path / "bad.npz"
    bad.write_bytes(b"not a session")
    with pytest.raises(RuntimeError, match="bad.npz failed"):
        run_child(bad, tmp_path / "r.npz", tmp_path / "r.json", timeout_s=120)


def test_the_summary_reads_the_acceptance_figures() -> None:
    from services.cli.bench_process import _summary

    rows = [{"minutes": m, "peak_rss_mib": rss, "cpu_s_per_input_min": cpu,
             "pipeline_s_per_input_min": wall}
            for m, rss, cpu, wall in ((1, 500.0, 10.0, 20.0), (10, 520.0, 11.0, 19.0),
                                      (30, 550.0, 9.0, 24.0))]
    sm = _summary(rows)
    assert sm["peak_rss_longest_vs_shortest"] == 1.1 and sm["peak_rss_longest_mib"] == 550.0
    assert sm["cpu_s_per_min_spread_pct"] == 10.0  # median 10: 9 and 11 are 10 % off
    assert sm["pipeline_s_per_min_spread_pct"] == 20.0  # median 20: 24 is 20 % off
