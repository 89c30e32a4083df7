"""Reports on walks with no full stride: speed from the pelvis, cadence and step length / width /
time from the steps, each marked with how it was obtained; stride values stay empty."""

from __future__ import annotations

import json

import numpy as np
import pytest
import typer
from typer.testing import CliRunner

from services import lab
from services.analysis.gait import analyse
from services.analysis.report import format_report
from services.cli.analysis import register
from services.lab.validation import realdata_dir
from services.motion.activities import Stand, Walk
from services.motion.gait_params import GaitParams, Subject, resolve_gait
from services.motion.procedural import generate
from services.result import SubjectSize

SUBJECT = Subject(1.75, 72.0)
GAIT = GaitParams(speed=1.25, cadence=110.0, step_width=0.12)
STRIDE_ONLY = ("stride_time_s", "stride_length_m", "stance_pct", "swing_pct",
               "double_support_pct", "single_support_pct")
REAL = realdata_dir() / "kineticstoolkit" / "walk.c3d"


def _arrays(m, frames: slice) -> dict[str, np.ndarray]:
    pos, _ = m.global_pose()
    return {"fps": np.array(m.fps), "root_pos": m.root_pos[frames],
            "joint_quat": m.local_quat[frames], "joint_pos": pos[frames],
            "contact": m.contact[frames].astype(float)}


@pytest.fixture(scope="module")
def short() -> dict[str, np.ndarray]:
    """1.33 s from the middle of a steady walk: two initial contacts, no full stride."""
    m = generate([Stand(0.5), Walk(16, GAIT)], SUBJECT, 60.0, heading=-0.6)
    return _arrays(m, slice(300, 380))


def test_no_stride_but_speed_cadence_and_steps(short):
    r = analyse(short, SubjectSize(SUBJECT.height_m, SUBJECT.mass_kg))
    cyc = resolve_gait(GAIT, SUBJECT)
    assert r["n_strides"] == {"left": 0, "right": 0}
    assert r["speed_mps"] == pytest.approx(GAIT.speed, rel=0.02)
    assert r["cadence_spm"] == pytest.approx(GAIT.cadence, rel=0.02)
    assert r["step_time_s"] == pytest.approx(cyc.step_time, rel=0.02)
    assert r["step_length_m"] == pytest.approx(cyc.step_length, rel=0.03)
    assert r["step_width_m"] == pytest.approx(GAIT.step_width, abs=0.015)
    assert r["methods"] == {"speed_mps": "pelvis", "cadence_spm": "steps",
                            "step_time_s": "steps", "step_length_m": "steps",
                            "step_width_m": "steps"}
    assert set(r["method_notes"]) == {"pelvis", "steps"}
    for k in STRIDE_ONLY:
        assert r[k] is None and r["left"][k] is None and r["right"][k] is None
    assert r["curves"]["knee"]["flexion"]["left"]["mean"] is None
    assert any("from the steps and the pelvis" in n for n in r["notes"])
    json.dumps(r, allow_nan=False)
    text = format_report(r)
    speed_row = next(line for line in text.splitlines() if line.startswith("Walking speed"))
    assert speed_row.rstrip().endswith("pelvis") and "1.25" in speed_row
    stride_row = next(line for line in text.splitlines() if line.startswith("Stride length"))
    assert stride_row.rstrip().endswith("—")
    assert "steps: from the steps" in text


def test_a_full_walk_marks_its_values_as_from_strides():
    m = generate([Stand(0.5), Walk(16, GAIT)], SUBJECT, 60.0)
    r = analyse(_arrays(m, slice(None)), None)
    assert sum(r["n_strides"].values()) > 4
    assert set(r["methods"].values()) == {"strides"} and "stance_pct" in r["methods"]


def test_standing_still_reports_nothing():
    m = generate([Stand(3.0)], SUBJECT, 60.0)
    r = analyse(_arrays(m, slice(None)), None)
    assert r["speed_mps"] is None and r["cadence_spm"] is None and r["methods"] == {}


@pytest.mark.skipif(not REAL.exists(), reason="shared real recordings not present")
def test_a_real_lab_trial_cut_short_agrees_with_its_strides():
    """The kineticstoolkit walk (one stride per foot) cut to its first 1.2 s: no full stride
    left (one step); its values agree with the whole trial's stride values within the trial's
    own variation (this one step: speed +9 %, cadence −4 %, step length +8 %)."""
    s = lab.lab_session(lab.read_c3d(REAL))
    t = s.truth
    full = {"fps": np.array(60.0), "root_pos": t["truth_root_pos"],
            "joint_quat": t["truth_joint_quat"], "joint_pos": t["truth_joint_pos"],
            "contact": t["truth_contact"]}
    size = SubjectSize(s.meta.subject.height_m, s.meta.subject.mass_kg)
    whole = analyse(full, size)
    cut = analyse({k: v if k == "fps" else v[:72] for k, v in full.items()}, size)
    assert sum(whole["n_strides"].values()) >= 2 and sum(cut["n_strides"].values()) == 0
    assert cut["speed_mps"] == pytest.approx(whole["speed_mps"], rel=0.12)
    assert cut["cadence_spm"] == pytest.approx(whole["cadence_spm"], rel=0.06)
    assert cut["step_length_m"] == pytest.approx(whole["step_length_m"], rel=0.12)
    assert cut["stride_length_m"] is None and cut["methods"]["speed_mps"] == "pelvis"


def test_report_command_on_a_short_walk(short, tmp_path):
    app = typer.Typer()
    register(app)
    path = tmp_path / "result.npz"
    np.savez(path, **short)
    r = CliRunner().invoke(app, ["report", str(path), "--json"])
    assert r.exit_code == 0, r.output
    data = json.loads(r.output)
    assert data["speed_mps"] == pytest.approx(GAIT.speed, rel=0.02)
    assert data["methods"]["cadence_spm"] == "steps"
