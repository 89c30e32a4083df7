"""Every export format, read back: C3D with ezc3d, .trc / .mot with the lab readers, BVH with
the BVH reader, CSV with the csv module."""

from __future__ import annotations

import csv
import io

import ezc3d
import numpy as np
import pytest
import typer
from typer.testing import CliRunner

from services.analysis import exports
from services.analysis.events import detect_events
from services.analysis.exports import FORMATS, export, frame_angles
from services.body.skeleton import JOINT_NAMES, NUM_JOINTS
from services.cli.analysis import register
from services.formats.axes import up_rotation
from services.formats.bvh import read_bvh
from services.formats.opensim import read_mot, read_trc
from services.motion.activities import Stand, Walk
from services.motion.gait_params import GaitParams, Subject
from services.motion.procedural import generate
from services.result import SubjectSize

FPS = 60.0
SUBJECT = SubjectSize(height_m=1.68, mass_kg=64.0)


@pytest.fixture(scope="module")
def run() -> dict[str, np.ndarray]:
    m = generate([Stand(0.5), Walk(6, GaitParams(speed=1.1)), Stand(0.5)],
                 Subject(SUBJECT.height_m, SUBJECT.mass_kg), FPS, heading=0.4)
    pos, _ = m.global_pose()
    T = m.num_frames
    rng = np.random.default_rng(4)
    grf = np.zeros((T, 2, 3))
    grf[..., 2] = m.contact * 500.0 + rng.uniform(0, 20, (T, 2)) * m.contact
    grf[..., 0] = m.contact * rng.normal(0, 30, (T, 2))
    grf[..., 1] = m.contact * rng.normal(0, 10, (T, 2))
    return {"fps": np.array(FPS), "root_pos": m.root_pos, "joint_quat": m.local_quat,
            "joint_pos": pos, "contact": m.contact.astype(float), "grf": grf,
            "torque": rng.normal(0, 20, (T, NUM_JOINTS - 1, 3)), "source": np.zeros(T)}


def _c3d(run, tmp_path) -> ezc3d.c3d:
    path = tmp_path / "run.c3d"
    path.write_bytes(export(run, "c3d", SUBJECT))
    return ezc3d.c3d(str(path), extract_forceplat_data=True)


def test_c3d_points_angles_and_parameters(run, tmp_path):
    c = _c3d(run, tmp_path)
    p = c["parameters"]
    labels = p["POINT"]["LABELS"]["value"]
    assert float(p["POINT"]["RATE"]["value"][0]) == FPS
    assert p["POINT"]["UNITS"]["value"][0] == "mm"
    pts = c["data"]["points"]
    T = run["root_pos"].shape[0]
    assert pts.shape[2] == T
    for j, name in enumerate(JOINT_NAMES):
        k = labels.index(name)
        assert np.allclose(pts[:3, k].T / 1000.0, run["joint_pos"][:, j], atol=1e-5)
    angles = frame_angles({k: np.asarray(v, float) for k, v in run.items()}, FPS)
    k = labels.index("LKneeAngles")
    assert "LKneeAngles" in p["POINT"]["ANGLES"]["value"]
    assert np.allclose(pts[:3, k].T, angles["left"]["knee"], atol=1e-3)
    assert "RHipMoment" in p["POINT"]["MOMENTS"]["value"]
    assert float(p["PROCESSING"]["Bodymass"]["value"][0]) == pytest.approx(64.0)
    assert float(p["PROCESSING"]["Height"]["value"][0]) == pytest.approx(1680.0)


def test_c3d_force_platforms_give_back_the_grf(run, tmp_path):
    c = _c3d(run, tmp_path)
    plates = c["data"]["platform"]
    assert len(plates) == 2
    for s in range(2):
        force = np.asarray(plates[s]["force"]).T
        assert np.allclose(force, run["grf"][:, s], atol=1e-3)
        loaded = run["grf"][:, s, 2] > 50
        cop = np.asarray(plates[s]["center_of_pressure"]).T[loaded] / 1000.0
        ankle = run["joint_pos"][loaded, 7 + s]
        assert np.allclose(cop[:, :2], ankle[:, :2], atol=1e-4)
        assert np.allclose(cop[:, 2], 0.0, atol=1e-6)


def test_c3d_events(run, tmp_path):
    c = _c3d(run, tmp_path)
    ev = c["parameters"]["EVENT"]
    want = detect_events(run["contact"], FPS)
    times = np.asarray(ev["TIMES"]["value"])[1]
    for side in ("left", "right"):
        for label, key in (("Foot Strike", "initial_contact"), ("Foot Off", "toe_off")):
            got = sorted(t for t, ctx, lab in zip(times, ev["CONTEXTS"]["value"],
                                                  ev["LABELS"]["value"], strict=True)
                         if ctx == side.capitalize() and lab == label)
            assert np.allclose(got, getattr(want[side], key), atol=1e-5)
            assert len(got) >= 2


def test_trc_round_trip_in_opensim_axes(run, tmp_path):
    path = tmp_path / "run.trc"
    path.write_bytes(export(run, "trc", SUBJECT))
    times, markers, units = read_trc(path)
    assert units == "mm" and list(markers) == list(JOINT_NAMES)
    assert np.allclose(np.diff(times), 1 / FPS, atol=1e-6)
    pelvis_file = markers["pelvis"]
    # y up in the file: its y is our z
    assert np.allclose(pelvis_file[:, 1] / 1000.0, run["root_pos"][:, 2], atol=1e-6)
    back = pelvis_file / 1000.0 @ up_rotation("y").T
    assert np.allclose(back, run["joint_pos"][:, 0], atol=1e-6)


def test_mot_angles_and_six_column_grf(run, tmp_path):
    path = tmp_path / "run.mot"
    path.write_bytes(export(run, "mot", SUBJECT))
    cols, data, header = read_mot(path)
    assert header["inDegrees"] == "yes" and int(header["nRows"]) == run["root_pos"].shape[0]
    angles = frame_angles({k: np.asarray(v, float) for k, v in run.items()}, FPS)
    assert np.allclose(data[:, cols.index("knee_flexion_l")], angles["left"]["knee"][:, 0],
                       atol=1e-5)
    assert np.allclose(data[:, cols.index("ankle_dorsiflexion_r")],
                       angles["right"]["ankle"][:, 0], atol=1e-5)
    for s, side in enumerate("lr"):
        grf_cols = [f"{side}_ground_force_{k}" for k in ("vx", "vy", "vz", "px", "py", "pz")]
        assert all(c in cols for c in grf_cols)
        assert np.allclose(data[:, cols.index(f"{side}_ground_force_vy")],
                           run["grf"][:, s, 2], atol=1e-5)  # OpenSim's y is up
        assert np.allclose(data[:, cols.index(f"{side}_ground_force_vz")],
                           -run["grf"][:, s, 1], atol=1e-5)
        assert np.allclose(data[:, cols.index(f"{side}_ground_force_px")],
                           run["joint_pos"][:, 7 + s, 0], atol=1e-5)


def test_bvh_round_trip(run, tmp_path):
    path = tmp_path / "run.bvh"
    path.write_bytes(export(run, "bvh", SUBJECT))
    m = read_bvh(path, height_m=SUBJECT.height_m, fps=FPS)
    pos, _ = m.global_pose()
    assert pos.shape == run["joint_pos"].shape
    assert np.abs(pos - run["joint_pos"]).max() < 2e-3


def test_csv_is_one_tidy_row_per_frame(run, tmp_path):
    text = export(run, "csv", SUBJECT).decode()
    rows = list(csv.reader(io.StringIO(text)))
    header, body = rows[0], np.array(rows[1:], dtype=float)
    T = run["root_pos"].shape[0]
    assert body.shape[0] == T and len(set(header)) == len(header)
    assert np.allclose(body[:, header.index("time_s")], np.arange(T) / FPS, atol=1e-5)
    assert np.allclose(body[:, header.index("left_ankle_z_m")], run["joint_pos"][:, 7, 2],
                       atol=1e-5)
    assert np.allclose(body[:, header.index("grf_right_z_n")], run["grf"][:, 1, 2], rtol=1e-5)
    assert np.array_equal(body[:, header.index("contact_left")], run["contact"][:, 0])


def test_exports_without_optional_arrays_and_subject(run):
    bare = {k: run[k] for k in ("fps", "root_pos", "joint_quat", "joint_pos")}
    for fmt in FORMATS:
        assert len(export(bare, fmt)) > 1000
    assert "ground_force" not in export(bare, "mot").decode()


def test_bad_requests_are_named(run):
    with pytest.raises(ValueError, match="not one of"):
        export(run, "fbx")
    with pytest.raises(ValueError, match="joint_pos"):
        export({k: v for k, v in run.items() if k != "joint_pos"}, "csv")
    with pytest.raises(ValueError, match="grf has shape"):
        export({**run, "grf": np.zeros((3, 2))}, "c3d")
    assert set(exports.MEDIA_TYPES) == set(FORMATS)


def test_export_command(run, tmp_path):
    app = typer.Typer()
    register(app)
    result = tmp_path / "result.npz"
    np.savez(result, **run)
    runner = CliRunner()
    out = tmp_path / "out" / "walk.trc"
    r = runner.invoke(app, ["export", str(result), "--format", "trc", "--out", str(out),
                            "--height", "1.68"])
    assert r.exit_code == 0, r.output
    assert read_trc(out)[1]["left_knee"].shape == (run["root_pos"].shape[0], 3)
    r = runner.invoke(app, ["export", str(result), "--format", "c3d", "--mass", "64"])
    assert r.exit_code == 0 and result.with_suffix(".c3d").is_file()
    bad = runner.invoke(app, ["export", str(result), "--format", "xls"])
    assert bad.exit_code == 2 and "not one of" in bad.output
