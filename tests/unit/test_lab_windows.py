"""`grip eval lab --window` (services.lab.windows): window starts at random phases
within the recording, cutting with the truth, errors that are zero for the truth and scale
with a wrong speed, and the command writing its section of docs/validation.md."""

from __future__ import annotations

from functools import cache
from pathlib import Path

import numpy as np
import pytest
import typer
from typer.testing import CliRunner

from services.body.skeleton import Skeleton
from services.cli.analysis import register
from services.lab import control as lc
from services.lab import windows as lw
from services.sensors.format import Session
from services.signals import contact_runs

FPS = 60.0


@cache
def _clip() -> Session:
    return lw.synthetic_clip(lw.SYNTHETIC_SEED, 2.0)


def _truth_prediction(s: Session, speed_scale: float = 1.0) -> dict[str, np.ndarray]:
    """RESULT arrays equal to a session's truth, its horizontal path scaled about frame 0."""
    t = s.truth
    root = t["truth_root_pos"].copy()
    root[:, :2] = root[0, :2] + speed_scale * (root[:, :2] - root[0, :2])
    joint_pos, _ = Skeleton(s.meta.subject.height_m).fk(t["truth_joint_quat"], root)
    return {"fps": np.array(s.fps), "root_pos": root, "joint_quat": t["truth_joint_quat"],
            "joint_pos": joint_pos, "contact": t["truth_contact"]}


def test_window_starts_cover_the_recording_at_random_phases():
    rng = np.random.default_rng(0)
    starts = lw.window_starts(600, FPS, 2.0, rng)  # 10 s: 1 + ceil(8 / 0.5) = 17 windows
    assert len(starts) == 17 and starts == sorted(starts)
    assert starts[0] >= 0 and starts[-1] <= 600 - 120
    assert np.diff(starts).max() < 2 * 0.5 * FPS  # overlapping: a hop under half a window
    phase = (np.array(starts) / FPS) % 1.1  # against a 1.1 s stride
    assert np.ptp(phase) > 0.7  # not locked to the cycle
    assert lw.window_starts(600, FPS, 2.0, np.random.default_rng(0)) == starts
    assert lw.window_starts(600, FPS, 2.0, np.random.default_rng(1)) != starts
    assert lw.window_starts(100, FPS, 2.0, rng) == []  # shorter than a window
    assert lw.window_starts(120, FPS, 2.0, rng) == [0]
    with pytest.raises(ValueError, match="window"):
        lw.window_starts(600, FPS, 0.0, rng)


def test_cut_restarts_time_and_keeps_the_truth_in_the_window():
    s = _clip()
    events = np.array([[0.1, 0, 0], [0.9, 1, 0], [1.5, 0, 1]])
    s.truth["truth_events"] = events
    w = lw.cut(s, 30, 60)
    assert w.num_frames == 60 and w.time[0] == 0.0
    np.testing.assert_array_equal(w.imu_acc, s.imu_acc[30:90])
    np.testing.assert_array_equal(w.truth["truth_root_pos"], s.truth["truth_root_pos"][30:90])
    np.testing.assert_allclose(w.truth["truth_events"], [[0.4, 1, 0]])  # 0.1 and 1.5 s out
    with pytest.raises(ValueError, match="cannot cut"):
        lw.cut(s, 100, 60)


def test_synthetic_clips_start_mid_stride():
    swinging = 0
    for seed in range(lw.SYNTHETIC_SEED, lw.SYNTHETIC_SEED + 6):
        s = lw.synthetic_clip(seed, 2.0)
        assert s.num_frames == 120
        c = s.insole_contact > 0.5
        swinging += not c[0].all()  # a foot in swing at the first frame
        assert sum(len(contact_runs(c[:, k])) for k in (0, 1)) >= 3  # walking, not standing
    # the cut falls at random phases: in single support (about two thirds of a stride) in
    # some clips, not aligned to a heel strike in all of them
    assert 1 <= swinging <= 5


def test_errors_are_zero_for_the_truth_and_follow_a_wrong_speed():
    s = _clip()
    exact = lw.gait_errors(s, _truth_prediction(s))
    assert exact["path_speed_err_pct"] == pytest.approx(0.0, abs=1e-9)
    if exact["speed_err_pct"] is not None:
        assert exact["speed_err_pct"] == pytest.approx(0.0, abs=1e-6)
    slow = lw.gait_errors(s, _truth_prediction(s, 0.8))
    assert slow["path_speed_err_pct"] == pytest.approx(20.0, abs=0.5)


def test_stats_are_the_median_and_the_90th_percentile():
    med, p90, n = lw.stats([1.0, 2.0, None, 3.0, 4.0, 5.0, 6.0, 7.0, 8.0, 9.0, 10.0])
    assert (med, n) == (5.5, 10) and p90 == pytest.approx(9.1)
    assert lw.stats([None]) == (None, None, 0)


def test_the_section_replaces_its_previous_self_only():
    doc = "# Validation\n\ntables\n"
    one = lw.with_section(doc, f"{lw.SECTION_BEGIN}\nfirst\n{lw.SECTION_END}")
    assert one.startswith(doc.rstrip("\n")) and "first" in one
    two = lw.with_section(one + "\nafter\n", f"{lw.SECTION_BEGIN}\nsecond\n{lw.SECTION_END}")
    assert "first" not in two and "second" in two and "tables" in two and "after" in two
    assert lw.section_of(two) == f"{lw.SECTION_BEGIN}\nsecond\n{lw.SECTION_END}"
    assert lw.section_of(doc) == ""


def test_eval_lab_window_command_writes_its_section(tmp_path: Path, monkeypatch):
    monkeypatch.setattr(lw, "SYNTHETIC_CLIPS", 2)
    c3d = lc.write_c3d(lc.control_trial(), tmp_path / "walk.c3d")
    out = tmp_path / "validation.md"
    out.write_text("# Validation\n\nthe full tables\n")
    app = typer.Typer()
    register(app)
    real = lw.evaluate_windows

    def two_clips(recs, window_s, model=None):
        return real(recs, window_s, model, synthetic=2)

    monkeypatch.setattr(lw, "evaluate_windows", two_clips)
    r = CliRunner().invoke(app, ["eval", "lab", str(c3d), "--window", "2.0", "--out", str(out)])
    assert r.exit_code == 0, r.output
    md = out.read_text()
    assert "the full tables" in md and "## Short trials: 2 s windows" in md
    assert "| walk | 10.5 |" in md and "| synthetic clips | fused |" in md
    assert "Acceptance (issue 17)" in md
