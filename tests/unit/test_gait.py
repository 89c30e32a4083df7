"""Gait analysis: known procedural gait parameters come back out; angle and moment conventions
against constructed poses; events; the `grip report` command."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
import typer
from typer.testing import CliRunner

from services.analysis import clinical_angles as ca
from services.analysis.events import contact_from_events, detect_events, match_events
from services.analysis.gait import analyse, estimate_height_m, recovered_stretches
from services.analysis.report import format_report
from services.body import rotations as rot
from services.body.skeleton import NUM_JOINTS, Skeleton
from services.cli.analysis import register
from services.motion.activities import Stand, Walk
from services.motion.gait_params import GaitParams, Pathology, Subject, resolve_gait
from services.motion.procedural import generate
from services.result import SubjectSize

FPS = 60.0
SUBJECT = Subject(1.75, 72.0)
SIZE = SubjectSize(SUBJECT.height_m, SUBJECT.mass_kg)
GAIT = GaitParams(speed=1.25, cadence=110.0, step_width=0.12)


def _arrays(motion) -> dict[str, np.ndarray]:
    pos, _ = motion.global_pose()
    return {"fps": np.array(motion.fps), "root_pos": motion.root_pos,
            "joint_quat": motion.local_quat, "joint_pos": pos,
            "contact": motion.contact.astype(float)}


@pytest.fixture(scope="module")
def walk() -> dict[str, np.ndarray]:
    return _arrays(generate([Stand(1.0), Walk(16, GAIT), Stand(1.0)], SUBJECT, FPS,
                            heading=0.7, start=(1.0, -2.0)))


@pytest.fixture(scope="module")
def result(walk) -> dict:
    return analyse(walk, SIZE)


def test_spatiotemporal_parameters_match_the_procedural_gait(result):
    cyc = resolve_gait(GAIT, SUBJECT)
    stance = 100 * (0.5 + 0.5 * cyc.double_support / cyc.step_time)
    assert result["n_strides"]["left"] >= 4 and result["n_strides"]["right"] >= 4
    assert result["speed_mps"] == pytest.approx(GAIT.speed, rel=0.02)
    assert result["cadence_spm"] == pytest.approx(GAIT.cadence, rel=0.01)
    assert result["stride_length_m"] == pytest.approx(2 * cyc.step_length, rel=0.02)
    assert result["stride_time_s"] == pytest.approx(2 * cyc.step_time, rel=0.01)
    assert result["step_length_m"] == pytest.approx(cyc.step_length, rel=0.03)
    assert result["step_width_m"] == pytest.approx(GAIT.step_width, rel=0.08)
    assert result["stance_pct"] == pytest.approx(stance, abs=1.0)
    assert result["double_support_pct"] == pytest.approx(2 * stance - 100, abs=2.0)
    assert result["stance_pct"] + result["swing_pct"] == pytest.approx(100.0)
    for side in ("left", "right"):
        assert result[side]["speed_mps"] == pytest.approx(GAIT.speed, rel=0.03)
        assert result[side]["sd"]["stride_time_s"] < 0.02
    for v in result["symmetry_index_pct"].values():
        assert abs(v) < 3.0


def test_gait_initiation_and_termination_are_left_out(result):
    first_ic = min(result["events"]["left"]["initial_contact_s"]
                   + result["events"]["right"]["initial_contact_s"])
    starts = [s["start_s"] for s in result["strides"]]
    assert min(starts) > first_ic  # the first stride (from standing) is not steady
    assert len(starts) < len(result["events"]["left"]["initial_contact_s"]) + len(
        result["events"]["right"]["initial_contact_s"]) - 2


def test_antalgic_gait_shows_in_the_symmetry_indices():
    gait = GaitParams(speed=1.1, cadence=105.0, pathology=Pathology("antalgic", 0, 1.0))
    r = analyse(_arrays(generate([Stand(1.0), Walk(16, gait), Stand(1.0)], SUBJECT, FPS)),
                SubjectSize(mass_kg=72.0))
    # the painful (left) side: shorter stance; the step onto it takes 1.15 / 0.85 as long
    assert r["left"]["stance_pct"] < r["right"]["stance_pct"] - 8
    assert r["symmetry_index_pct"]["step_time_s"] == pytest.approx(30.0, abs=3.0)
    assert r["symmetry_index_pct"]["stance_pct"] < -10


def test_curves_have_101_samples_and_the_expected_shape(result):
    cyc = resolve_gait(GAIT, SUBJECT)
    knee = result["curves"]["knee"]["flexion"]
    for side in ("left", "right"):
        mean = np.array(knee[side]["mean"])
        assert mean.shape == (101,) and len(knee[side]["sd"]) == 101
        # the swing knee peak is planned; the CoM correction moves the hips by a few cm
        assert mean.max() == pytest.approx(math.degrees(cyc.knee_peak[0]), abs=6.0)
        assert np.argmax(mean) > 60  # peak knee flexion in swing
        hip = np.array(result["curves"]["hip"]["flexion"][side]["mean"])
        assert hip[0] > 15 and hip.min() < 0  # flexed at initial contact, extended late
    pelvis_rot = np.array(result["curves"]["pelvis"]["rotation"]["left"]["mean"])
    assert pelvis_rot[0] > 1.0  # the leading side is forward at its initial contact
    assert result["moments"] is None and any("moments" in n for n in result["notes"])


def test_result_is_strict_json(result):
    text = json.dumps(result, allow_nan=False)
    assert "speed_mps" in text and "cadence_spm" in text and "stride_length_m" in text


def test_standing_gives_no_strides():
    r = analyse(_arrays(generate([Stand(4.0)], SUBJECT, FPS)), None)
    assert r["n_strides"] == {"left": 0, "right": 0}
    assert r["speed_mps"] is None and r["notes"]
    assert "Strides analysed: left 0, right 0" in format_report(r)


def test_cardan_yxz_round_trip_and_order():
    rng = np.random.default_rng(0)
    e = rng.uniform(-1.2, 1.2, size=(200, 3))
    q = ca.yxz_to_quat(e)
    assert np.allclose(ca.cardan_yxz(q), e, atol=1e-9)
    a, b, c = 0.3, -0.2, 0.5
    about = [rot.axis_angle_to_quat(np.array(v) * x) for v, x in
             (([0, 1, 0], a), ([1, 0, 0], b), ([0, 0, 1], c))]
    manual = rot.quat_mul(rot.quat_mul(about[0], about[1]), about[2])
    assert np.allclose(ca.cardan_yxz(manual[None])[0], [a, b, c])


def _pose(joint: str, axis: list[float], angle_deg: float) -> np.ndarray:
    q = np.tile(rot.identity_quat((NUM_JOINTS,)), (1, 1, 1))
    aa = np.radians(angle_deg) * np.array(axis, dtype=float)
    for side in ("left", "right"):
        q[0, ca.JOINT_BODY[(joint, side)]] = rot.axis_angle_to_quat(aa)
    return q


def test_clinical_sign_conventions_on_constructed_poses():
    # thigh swung forward (about −y): hip flexion, the same sign on both sides
    hip = ca.joint_angles(_pose("hip", [0, -1, 0], 30))["hip"]
    assert hip["left"][0, 0] == pytest.approx(30) and hip["right"][0, 0] == pytest.approx(30)
    # knee bent (shank swung back, about +y): flexion
    knee = ca.joint_angles(_pose("knee", [0, 1, 0], 40))["knee"]
    assert knee["left"][0, 0] == pytest.approx(40) and knee["right"][0, 0] == pytest.approx(40)
    # toes up (about −y): dorsiflexion
    ankle = ca.joint_angles(_pose("ankle", [0, -1, 0], 10))["ankle"]
    assert ankle["left"][0, 0] == pytest.approx(10) and ankle["right"][0, 0] == pytest.approx(10)
    # both thighs swung toward +y (the left one abducts, the right one adducts)
    frontal = ca.joint_angles(_pose("hip", [1, 0, 0], 10))["hip"]
    assert frontal["left"][0, 1] == pytest.approx(-10) and frontal["right"][0, 1] == \
        pytest.approx(10)
    # toes turned to +y: external rotation on the left, internal on the right
    turn = ca.joint_angles(_pose("hip", [0, 0, 1], 15))["hip"]
    assert turn["left"][0, 2] == pytest.approx(-15) and turn["right"][0, 2] == pytest.approx(15)
    # pelvis tipped forward, left side up, left side forward (turned clockwise from above)
    pel = rot.quat_mul(rot.axis_angle_to_quat(np.radians([0.0, 10.0, 0.0])),
                       rot.quat_mul(rot.axis_angle_to_quat(np.radians([4.0, 0.0, 0.0])),
                                    rot.axis_angle_to_quat(np.radians([0.0, 0.0, -5.0]))))
    p = ca.pelvis_angles(pel[None], np.zeros(1))
    assert p["left"][0] == pytest.approx([10.0, 4.0, 5.0], abs=1e-6)
    assert p["right"][0] == pytest.approx([10.0, -4.0, -5.0], abs=1e-6)


def test_moment_vectors_invert_the_hinge_torques_and_signs():
    rng = np.random.default_rng(1)
    T = 50
    local = np.tile(rot.identity_quat((NUM_JOINTS,)), (T, 1, 1))
    local[:, 1:] = rot.euler_xyz_to_quat(rng.uniform(-0.8, 0.8, size=(T, NUM_JOINTS - 1, 3)))
    m_true = rng.normal(size=(T, NUM_JOINTS - 1, 3)) * 50
    m_parent = rot.quat_apply(local[:, 1:], m_true)
    tau = np.einsum("tjik,tji->tjk", ca.hinge_axes(local[:, 1:]), m_parent)
    assert np.allclose(ca.moment_vectors(tau, local), m_true, atol=1e-8)
    # a pure y-hinge torque: +y extends the hip, flexes the knee, plantarflexes the ankle
    tau = np.zeros((1, NUM_JOINTS - 1, 3))
    for j in (1, 2, 4, 5, 7, 8):
        tau[0, j - 1, 1] = 70.0
    m = ca.joint_moments(tau, np.tile(rot.identity_quat((NUM_JOINTS,)), (1, 1, 1)), 70.0)
    for side in ("left", "right"):
        assert m["hip"][side][0, 0] == pytest.approx(1.0)
        assert m["knee"][side][0, 0] == pytest.approx(-1.0)
        assert m["ankle"][side][0, 0] == pytest.approx(1.0)
    with pytest.raises(ValueError, match="mass_kg"):
        ca.joint_moments(tau, np.tile(rot.identity_quat((NUM_JOINTS,)), (1, 1, 1)), 0.0)


def test_a_knee_bent_to_a_right_angle_gives_a_bounded_moment():
    # at y = 90° the x and z hinge axes coincide: the exact inverse blows up
    local = np.tile(rot.identity_quat((NUM_JOINTS,)), (3, 1, 1))
    for k, deg in enumerate((89.99, 90.0, 60.0)):
        local[k, 4] = rot.euler_xyz_to_quat(np.radians([0.0, deg, 0.0]))
    tau = np.zeros((3, NUM_JOINTS - 1, 3))
    tau[:, 3] = [100.0, 50.0, 20.0]  # left knee's x, y, z hinges, N·m
    m = ca.moment_vectors(tau, local, [4])[:, 0]
    assert np.isfinite(m).all() and np.abs(m).max() < 2000.0
    # away from the singularity the moment still reproduces the hinge torques exactly
    axes = ca.hinge_axes(local[2:, 4])[0]
    assert np.allclose(axes.T @ rot.quat_apply(local[2, 4], m[2]), tau[2, 3], atol=1e-9)


def test_moments_curves_from_torques(walk):
    T = walk["root_pos"].shape[0]
    torque = np.zeros((T, NUM_JOINTS - 1, 3))
    torque[:, 4 - 1, 1] = -35.0  # a constant left knee extensor moment of 0.5 N·m/kg
    r = analyse({**walk, "torque": torque, "source": np.zeros(T)}, SubjectSize(mass_kg=70.0))
    left = np.array(r["moments"]["knee"]["extension"]["left"]["mean"])
    assert r["moments"]["knee"]["extension"]["left"]["n"] >= 4
    assert np.allclose(left, 0.5, atol=0.05)
    recovered = np.ones(T)
    assert analyse({**walk, "torque": torque, "source": recovered}, SubjectSize(mass_kg=70.0))[
        "moments"]["knee"]["extension"]["left"]["n"] == 0
    assert not any("fell" in n for n in r["notes"])  # all simulated: nothing to say


def test_recovered_frames_are_named_in_the_notes(walk):
    T = walk["root_pos"].shape[0]
    source = np.zeros(T)
    source[:40] = 1.0  # from the first frame
    source[100:130] = 1.0
    notes = analyse({**walk, "source": source}, SIZE)["notes"]
    want = f"recovered in 2 stretch(es): {100 * 70 / T:.0f} % of the frames"
    assert any(want in n for n in notes), notes
    assert recovered_stretches(source) == 2 and recovered_stretches(np.zeros(T)) == 0


def test_events_from_contact_and_matching():
    c = np.zeros((120, 2))
    c[30:90, 0] = 1.0
    c[50:52, 1] = 1.0  # a 2-frame blip is noise
    ev = detect_events(c, FPS)
    assert ev["left"].initial_contact == pytest.approx([29.5 / FPS])
    assert ev["left"].toe_off == pytest.approx([89.5 / FPS])
    assert ev["right"].initial_contact.size == 0
    bounce = c.copy()
    bounce[36:41, 0] = 0.0  # a 0.08 s rebound after the heel strike is not a swing
    bounce[112:116, 0] = 1.0  # nor a 0.07 s toe scuff in the next swing a stance
    left = detect_events(bounce, FPS)["left"]
    assert left.initial_contact == pytest.approx([29.5 / FPS])
    assert left.toe_off == pytest.approx([89.5 / FPS])
    scuffed = c.copy()  # a 0.33 s swing with a toe scuff in its middle is still a swing
    scuffed[50:70, 0] = 0.0
    scuffed[58:61, 0] = 1.0
    assert detect_events(scuffed, FPS)["left"].initial_contact == pytest.approx(
        [29.5 / FPS, 69.5 / FPS])
    step = c.copy()
    step[50:70, 0] = 0.0  # a real 0.33 s swing splits the contact in two
    assert detect_events(step, FPS)["left"].initial_contact == pytest.approx(
        [29.5 / FPS, 69.5 / FPS])
    back = contact_from_events(ev, np.arange(120) / FPS)
    assert np.array_equal(back[:, 0], c[:, 0])
    err = match_events(np.array([1.0, 2.02, 5.0]), np.array([1.01, 2.0, 3.0]), 0.05)
    assert err == pytest.approx([-0.01, 0.02])


def test_height_estimate_from_joint_positions(walk):
    assert estimate_height_m(walk["joint_pos"]) == pytest.approx(SUBJECT.height_m, rel=1e-3)


def test_bad_input_is_named():
    with pytest.raises(ValueError, match="contact"):
        analyse({"fps": 60.0, "root_pos": np.zeros((10, 3)),
                 "joint_quat": np.zeros((10, 24, 4)), "joint_pos": np.zeros((10, 24, 3))})
    with pytest.raises(ValueError, match="joint_quat has shape"):
        analyse({"fps": 60.0, "root_pos": np.zeros((10, 3)), "joint_quat": np.zeros((10, 4)),
                 "joint_pos": np.zeros((10, 24, 3)), "contact": np.zeros((10, 2))})
    with pytest.raises(ValueError, match="fps"):
        analyse({"fps": 0.0, "root_pos": np.zeros((10, 3)),
                 "joint_quat": np.zeros((10, 24, 4)), "joint_pos": np.zeros((10, 24, 3)),
                 "contact": np.zeros((10, 2))})


def test_report_command(walk, tmp_path):
    app = typer.Typer()
    register(app)
    path = tmp_path / "result.npz"
    skel = Skeleton(SUBJECT.height_m)
    assert skel.height_m == SUBJECT.height_m
    np.savez(path, **walk)
    runner = CliRunner()
    r = runner.invoke(app, ["report", str(path), "--json", "--mass", "72"])
    assert r.exit_code == 0, r.output
    data = json.loads(r.output)
    assert data["speed_mps"] == pytest.approx(GAIT.speed, rel=0.02)
    assert {"cadence_spm", "stride_length_m", "left", "right"} <= set(data)
    assert data["subject"]["mass_kg"] == 72.0
    text = runner.invoke(app, ["report", str(path)])
    assert text.exit_code == 0 and "Walking speed" in text.output and "Cadence" in text.output
    bad = runner.invoke(app, ["report", str(tmp_path / "missing.npz")])
    assert bad.exit_code == 2 and "no such file" in bad.output
