"""Procedural gait generator: contacts, floor, speed, joint ranges, smoothness, determinism."""

from __future__ import annotations

import math
from functools import cache

import numpy as np
import pytest

from services.body import rotations as rot
from services.body.skeleton import JOINT_INDEX
from services.motion.activities import (
    BackwardSteps,
    SideSteps,
    Stand,
    TurnInPlace,
    Walk,
    draw_gait,
    draw_subject,
)
from services.motion.clip import Motion
from services.motion.gait_params import GaitParams, Pathology, Subject, natural_cadence
from services.motion.procedural import generate, generate_motion
from services.motion.soles import sole_world, stance_slides
from services.signals import contact_runs

SUBJECT = Subject(1.75, 72.0)
J = JOINT_INDEX


def _walk(speed: float, steps: int = 12, **kw: object) -> list:
    return [Stand(0.8), Walk(steps, GaitParams(speed=speed, **kw))]


CASES = {
    "walk_0.3": _walk(0.3, 8),
    "walk_1.2": _walk(1.2),
    "walk_2.0": _walk(2.0, 14),
    "walk_wide_slow_cadence": _walk(1.0, cadence=85.0, step_width=0.2, toe_out_deg=15.0),
    "turn_180_walking": [Stand(0.5), Walk(9, GaitParams(speed=1.0), turn_deg=180.0)],
    "turn_-120_walking": [Stand(0.5), Walk(7, GaitParams(speed=1.4), turn_deg=-120.0, lead=1)],
    "turn_on_spot": [Stand(0.5), TurnInPlace(180.0), TurnInPlace(-90.0)],
    "side_steps": [Stand(0.5), SideSteps(3, 1, 0.35), SideSteps(2, -1, 0.25)],
    "backward": [Stand(0.5), BackwardSteps(6, 0.6)],
    "weight_shift": [Stand(5.0, weight_shift=True, shift_period=2.5)],
    "stiff_knee": _walk(1.0, pathology=Pathology("stiff_knee", 0, 1.0)),
    "antalgic": _walk(1.0, pathology=Pathology("antalgic", 1, 1.0)),
    "crouch": _walk(0.8, pathology=Pathology("crouch", None, 1.0)),
    "reduced_arm_swing": _walk(1.2, pathology=Pathology("reduced_arm_swing", None, 1.0)),
    "trendelenburg": _walk(1.0, pathology=Pathology("trendelenburg", 0, 1.0)),
    "shuffling": _walk(0.7, cadence=125.0, pathology=Pathology("shuffling", None, 1.0)),
    "wide_feet_roll": _walk(1.2, heel_strike_scale=1.4, toe_off_scale=1.3,
                            knee_flexion_scale=1.15, arm_phase=0.3),
}


@cache
def _motion(name: str) -> Motion:
    return generate(CASES[name], SUBJECT)


@cache
def _pose(name: str) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    m = _motion(name)
    pos, glob = m.global_pose()
    return pos, glob, sole_world(m.skeleton, pos, glob)


def _strikes(m: Motion, side: int) -> list[int]:
    return [a for a, _ in contact_runs(m.contact[:, side] > 0.5) if a > 0]


def _heading_frame(m: Motion, pos: np.ndarray, joint: int) -> np.ndarray:
    """Forward offset of a joint from the pelvis along the pelvis heading, (T,)."""
    h = rot.heading_angle(m.local_quat[:, 0])
    d = pos[:, joint, :2] - pos[:, 0, :2]
    return d[:, 0] * np.cos(h) + d[:, 1] * np.sin(h)


@pytest.mark.parametrize("name", list(CASES))
def test_stance_feet_do_not_slide(name: str) -> None:
    slides = stance_slides(_motion(name))
    assert len(slides) >= 2
    worst = max(s[3] for s in slides)
    assert worst <= 0.005, f"a stance foot slid {worst * 1000:.2f} mm"
    # and, point by point: a sole point touching the floor (z < 1 mm) stays where it touched
    _, _, soles = _pose(name)
    for side, a, b, _ in slides:
        for p in range(3):
            pts = soles[a : b + 1, side, p]
            down = pts[pts[:, 2] < 0.001, :2]
            if len(down):
                assert np.linalg.norm(down - down[0], axis=-1).max() <= 0.005


@pytest.mark.parametrize("name", list(CASES))
def test_nothing_penetrates_the_floor_and_contacts_touch_it(name: str) -> None:
    m = _motion(name)
    pos, _, soles = _pose(name)
    assert soles[..., 2].min() >= -0.001
    assert pos[..., 2].min() >= -0.001
    lowest = soles[..., 2].min(axis=-1)  # (T, 2)
    touching = m.contact > 0.5
    assert np.abs(lowest[touching]).max() <= 0.005
    # a foot in the air is really off the floor at mid-swing (a shuffling foot barely is)
    clear = 0.005 if name == "shuffling" else 0.01
    for side in (0, 1):
        for a, b in contact_runs(~touching[:, side]):
            if b - a > 6:
                assert lowest[(a + b) // 2, side] > clear


@pytest.mark.parametrize("speed", [0.3, 0.8, 1.2, 1.6, 2.0])
@pytest.mark.parametrize("cadence_factor", [0.88, 1.0, 1.12])
def test_walking_speed_and_cadence_match_the_request(speed: float, cadence_factor: float) -> None:
    cadence = natural_cadence(speed, SUBJECT.height_m) * cadence_factor
    m = generate([Stand(0.5), Walk(14, GaitParams(speed=speed, cadence=cadence))], SUBJECT)
    hs = sorted(_strikes(m, 0) + _strikes(m, 1))
    a, b = hs[3], hs[-3]  # steady state, away from initiation and termination
    dt = (b - a) / m.fps
    measured = np.linalg.norm(m.root_pos[b, :2] - m.root_pos[a, :2]) / dt
    assert measured == pytest.approx(speed, rel=0.05)
    steps = sum(a <= h < b for h in hs)
    assert steps / dt * 60.0 == pytest.approx(cadence, rel=0.05)


def test_stride_length_and_step_width_are_honoured() -> None:
    m = generate(
        [Stand(0.5), Walk(12, GaitParams(speed=1.1, stride_length=1.5, step_width=0.16))], SUBJECT
    )
    pos, _ = m.global_pose()
    left = [pos[a, J["left_ankle"], :2] for a in _strikes(m, 0)]
    right = [pos[a, J["right_ankle"], :2] for a in _strikes(m, 1)]
    strides = [np.linalg.norm(q - p) for p, q in zip(left[1:-2], left[2:-1], strict=True)]
    assert np.median(strides) == pytest.approx(1.5, rel=0.05)
    widths = [abs(p[1] - q[1]) for p, q in zip(left[1:-1], right[1:-1], strict=False)]
    assert np.median(widths) == pytest.approx(0.16, abs=0.01)


@cache
def _random(seed: int, seconds: float = 25.0) -> Motion:
    return generate_motion(seed, seconds)


@pytest.mark.parametrize("seed", [0, 1, 2, 3, 4, 5])
def test_random_programmes_are_clean(seed: int) -> None:
    m = _random(seed)
    assert m.num_frames == 25 * 60
    q = m.local_quat
    assert np.abs(np.linalg.norm(q, axis=-1) - 1.0).max() < 1e-9
    assert np.isfinite(m.root_pos).all()
    pos, glob = m.global_pose()
    soles = sole_world(m.skeleton, pos, glob)
    assert soles[..., 2].min() >= -0.001 and pos[..., 2].min() >= -0.001
    assert max(s[3] for s in stance_slides(m)) <= 0.005
    assert m.contact.shape == (m.num_frames, 2) and set(np.unique(m.contact)) <= {0.0, 1.0}
    assert m.labels and "stand" in m.labels


def test_deterministic_in_the_seed_and_seeds_differ() -> None:
    a, b, c = generate_motion(11, 8.0), generate_motion(11, 8.0), generate_motion(12, 8.0)
    np.testing.assert_array_equal(a.local_quat, b.local_quat)
    np.testing.assert_array_equal(a.root_pos, b.root_pos)
    assert (a.height_m, a.mass_kg) == (b.height_m, b.mass_kg)
    assert a.height_m != c.height_m
    assert np.abs(a.local_quat - c.local_quat).max() > 0.1
    assert generate_motion(3, 2.5, fps=100.0).num_frames == 250


def test_subjects_are_within_the_ranges() -> None:
    rng = np.random.default_rng(0)
    subjects = [draw_subject(rng) for _ in range(2000)]
    h = np.array([s.height_m for s in subjects])
    w = np.array([s.mass_kg for s in subjects])
    bmi = w / h**2
    assert h.min() >= 1.45 and h.max() <= 2.0 and np.ptp(h) > 0.5
    assert w.min() >= 40.0 and w.max() <= 130.0 and np.ptp(w) > 60.0
    assert bmi.min() >= 16.0 and bmi.max() <= 40.0
    for seed in range(4):
        m = _random(seed)
        assert 1.45 <= m.height_m <= 2.0 and 40.0 <= m.mass_kg <= 130.0
        assert 16.0 <= m.mass_kg / m.height_m**2 <= 40.0


def test_random_programmes_cover_the_activities() -> None:
    labels = set()
    for seed in range(30):
        labels.update(generate_motion(seed, 30.0).labels)
    for want in (
        "stand",
        "walk",
        "gait_initiation",
        "gait_termination",
        "turn_walking",
        "turn_in_place",
        "side_step",
        "backward_step",
        "weight_shift",
    ):
        assert want in labels
    assert any(lab.startswith("pathology:") for lab in labels)


def test_motion_is_c1_smooth() -> None:
    """A velocity jump would make finite-difference accelerations grow with the frame rate;
    a C1 motion's stay bounded."""
    prog = [
        Stand(0.5),
        Walk(6, GaitParams(speed=1.5)),
        TurnInPlace(90.0),
        SideSteps(1, 1),
        BackwardSteps(3),
        Stand(2.0, weight_shift=True),
    ]
    peaks = []
    for fps in (60.0, 240.0):
        pos, _ = generate(prog, SUBJECT, fps).global_pose()
        acc = np.linalg.norm(np.diff(pos, 2, axis=0), axis=-1) * fps**2
        peaks.append(acc.max())
        dq = rot.quat_geodesic(
            generate(prog, SUBJECT, fps).local_quat[1:],
            generate(prog, SUBJECT, fps).local_quat[:-1],
        )
        assert dq.max() * fps < 25.0  # rad/s: no rotation jumps
    assert peaks[1] < 2.0 * peaks[0], peaks
    assert peaks[1] < 400.0


def _swing_knee_peaks(m: Motion, side: int) -> np.ndarray:
    knee = np.degrees(rot.quat_angle(m.local_quat[:, J["left_knee"] + side]))
    runs = contact_runs(m.contact[:, side] < 0.5)[1:-1]
    return np.array([knee[a : b + 1].max() for a, b in runs])


def _hip_flexion(m: Motion, side: int) -> np.ndarray:
    d = rot.quat_apply(m.local_quat[:, J["left_hip"] + side], np.array([0.0, 0.0, -1.0]))
    return np.degrees(np.arctan2(d[:, 0], -d[:, 2]))


def test_joint_ranges_of_normal_walking() -> None:
    m = _motion("walk_1.2")
    T = m.num_frames
    steady = slice(T // 4, 3 * T // 4)
    for side in (0, 1):
        peaks = _swing_knee_peaks(m, side)
        assert 55.0 <= np.median(peaks) <= 70.0  # ≈ 60° knee flexion in swing
        knee = np.degrees(rot.quat_angle(m.local_quat[steady, J["left_knee"] + side]))
        stance = m.contact[steady, side] > 0.5
        assert knee[stance].min() < 14.0 and knee[stance].max() < 45.0
        hip = _hip_flexion(m, side)[steady]
        assert -25.0 <= hip.min() <= -3.0 and 25.0 <= hip.max() <= 50.0
        ankle = np.degrees(rot.quat_to_euler_xyz(m.local_quat[steady, J["left_ankle"] + side]))
        assert -30.0 <= ankle[:, 1].min() <= -8.0 and 8.0 <= ankle[:, 1].max() <= 35.0


def test_ankle_rockers_heel_strike_foot_flat_toe_off() -> None:
    m = _motion("walk_1.2")
    _, _, soles = _pose("walk_1.2")
    for side in (0, 1):
        for a, b in contact_runs(m.contact[:, side] > 0.5)[1:-1]:
            z = soles[:, side, :, 2]  # heel, ball, toe
            assert z[a, 0] < 1e-4 and z[a, 2] > 0.02  # heel strike: toes up
            mid = (a + b) // 2 - (b - a) // 8
            assert np.abs(z[mid]).max() < 1e-4  # foot flat
            assert z[b, 2] < 1e-4 and z[b, 0] > 0.08  # toe-off: heel high, toes down
            assert z[b, 1] < 0.003  # ... rolling about the toe base


def test_upper_body_arms_down_elbows_bent_counter_rotating() -> None:
    m = _motion("walk_1.2")
    pos, _, _ = _pose("walk_1.2")
    T = m.num_frames
    for name in ("left", "right"):
        drop = pos[:, J[f"{name}_shoulder"], 2] - pos[:, J[f"{name}_wrist"], 2]
        assert drop.min() > 0.4  # arms hang down (the rest pose holds them out sideways)
        elbow = np.degrees(rot.quat_angle(m.local_quat[:, J[f"{name}_elbow"]]))
        assert elbow.min() >= 5.0 and elbow.max() <= 50.0
    steady = slice(T // 4, 3 * T // 4)
    left_wrist = _heading_frame(m, pos, J["left_wrist"])[steady]
    right_ankle = _heading_frame(m, pos, J["right_ankle"])[steady]
    left_ankle = _heading_frame(m, pos, J["left_ankle"])[steady]
    assert np.corrcoef(left_wrist, right_ankle)[0, 1] > 0.6
    assert np.corrcoef(left_wrist, left_ankle)[0, 1] < -0.6
    assert 0.1 < np.ptp(left_wrist) < 0.5
    head = np.degrees(
        rot.quat_to_euler_xyz(
            rot.quat_mul(
                rot.quat_conj(rot.heading_quat(m.local_quat[:, 0])),
                m.global_pose()[1][:, J["head"]],
            )
        )
    )
    assert np.abs(head[:, 0]).max() < 5.0 and np.abs(head[:, 1]).max() < 15.0


def test_pelvis_bobs_sways_and_rotates() -> None:
    m = _motion("walk_1.2")
    pos, _, _ = _pose("walk_1.2")
    T = m.num_frames
    steady = slice(T // 4, 3 * T // 4)
    assert 0.02 <= np.ptp(m.root_pos[steady, 2]) <= 0.07
    lateral = m.root_pos[steady, 1] - np.mean(m.root_pos[steady, 1])
    stance_side = m.contact[steady, 0] - m.contact[steady, 1]  # +1 on the left foot alone
    assert 0.01 < np.ptp(lateral) < 0.12
    assert np.corrcoef(lateral, stance_side)[0, 1] > 0.4  # toward the stance foot (+y = left)
    yaw = np.degrees(np.unwrap(rot.heading_angle(m.local_quat[steady, 0])))
    assert 4.0 < np.ptp(yaw) < 25.0


def _stance_times(m: Motion, side: int) -> float:
    runs = contact_runs(m.contact[:, side] > 0.5)[1:-1]
    return float(np.median([(b - a + 1) / m.fps for a, b in runs]))


def test_pathological_patterns_differ_from_normal() -> None:
    normal = generate(_walk(1.0), SUBJECT)
    stiff = _motion("stiff_knee")
    assert np.median(_swing_knee_peaks(stiff, 0)) < np.median(_swing_knee_peaks(normal, 0)) - 10
    antalgic = _motion("antalgic")  # painful right leg: shorter stance on it
    assert _stance_times(antalgic, 1) < 0.85 * _stance_times(antalgic, 0)
    crouch = _motion("crouch")
    knee = np.degrees(rot.quat_angle(crouch.local_quat[:, J["left_knee"]]))
    T = crouch.num_frames
    stance = crouch.contact[T // 4 : 3 * T // 4, 0] > 0.5
    assert knee[T // 4 : 3 * T // 4][stance].min() > 20.0
    for name in ("reduced_arm_swing",):
        m = _motion(name)
        base = generate(_walk(1.2), SUBJECT)
        swing = [
            np.ptp(_heading_frame(x, x.global_pose()[0], J["left_wrist"])[100:-100])
            for x in (m, base)
        ]
        assert swing[0] < 0.4 * swing[1]
    tr = _motion("trendelenburg")  # weak left abductors: the right side drops in left stance
    roll = np.degrees(
        rot.quat_to_euler_xyz(
            rot.quat_mul(rot.quat_conj(rot.heading_quat(tr.local_quat[:, 0])), tr.local_quat[:, 0])
        )[:, 0]
    )
    left_alone = (tr.contact[:, 0] > 0.5) & (tr.contact[:, 1] < 0.5)
    right_alone = (tr.contact[:, 1] > 0.5) & (tr.contact[:, 0] < 0.5)
    assert roll[left_alone].max() > 8.0 and roll[right_alone].min() > -6.0
    assert "pathology:trendelenburg" in tr.labels


def test_gait_initiation_and_termination_start_and_end_standing() -> None:
    m = _motion("walk_1.2")
    v = np.linalg.norm(np.diff(m.root_pos[:, :2], axis=0), axis=-1) * m.fps
    first_lift = min(b for s in (0, 1) for _, b in contact_runs(m.contact[:, s] > 0.5)[:1])
    assert np.all(m.contact[:first_lift] > 0.5)
    assert v[:20].max() < 0.1 and v[-20:].max() < 0.05
    assert np.all(m.contact[-20:] > 0.5)
    assert v.max() > 1.0
    for lab in ("walk", "gait_initiation", "gait_termination"):
        assert lab in m.labels


def test_turns_while_walking_and_on_the_spot() -> None:
    for name, turn in (("turn_180_walking", 180.0), ("turn_-120_walking", -120.0)):
        m = _motion(name)
        yaw = np.degrees(np.unwrap(rot.heading_angle(m.local_quat[:, 0])))
        assert yaw[-1] - yaw[0] == pytest.approx(turn, abs=4.0)
    m = _motion("turn_on_spot")
    yaw = np.degrees(np.unwrap(rot.heading_angle(m.local_quat[:, 0])))
    assert yaw.max() - yaw[0] == pytest.approx(180.0, abs=4.0)
    assert yaw[-1] - yaw[0] == pytest.approx(90.0, abs=4.0)
    assert np.linalg.norm(m.root_pos[:, :2] - m.root_pos[0, :2], axis=-1).max() < 0.15


def test_side_and_backward_steps_go_where_asked() -> None:
    m = _motion("side_steps")
    k = SUBJECT.height_m / 1.70
    assert m.root_pos[-1, 1] - m.root_pos[0, 1] == pytest.approx(
        (3 * 0.35 - 2 * 0.25) * k, abs=0.03
    )
    assert abs(m.root_pos[-1, 0] - m.root_pos[0, 0]) < 0.05
    b = _motion("backward")
    assert b.root_pos[-1, 0] - b.root_pos[0, 0] < -1.0
    assert "backward_step" in b.labels and "side_step" in m.labels


def test_weight_shifting_moves_the_pelvis_over_each_foot() -> None:
    m = _motion("weight_shift")
    assert np.all(m.contact > 0.5)
    assert np.ptp(m.root_pos[:, 1]) > 0.06
    assert "weight_shift" in m.labels


def test_bad_requests_raise_clear_errors() -> None:
    with pytest.raises(ValueError, match="speed"):
        GaitParams(speed=4.0)
    with pytest.raises(ValueError, match="cadence or stride_length"):
        GaitParams(cadence=100.0, stride_length=1.4)
    with pytest.raises(ValueError, match="kind"):
        Pathology("limp")
    with pytest.raises(ValueError, match="needs a side"):
        Pathology("antalgic")
    with pytest.raises(ValueError, match="steps"):
        Walk(1)
    with pytest.raises(ValueError, match="per step"):
        generate([Walk(4, turn_deg=180.0)], SUBJECT)
    with pytest.raises(ValueError, match="height_m"):
        Subject(3.5, 70.0)
    with pytest.raises(ValueError, match="seconds"):
        generate_motion(0, 0.0)
    with pytest.raises(ValueError, match="no activities"):
        generate([], SUBJECT)
    with pytest.raises(ValueError, match="step length"):
        generate([Walk(6, GaitParams(speed=2.4, cadence=60.0))], SUBJECT)


def test_fps_changes_sampling_not_content() -> None:
    a = generate(CASES["walk_1.2"], SUBJECT, 60.0)
    b = generate(CASES["walk_1.2"], SUBJECT, 120.0)
    assert b.num_frames == pytest.approx(2 * a.num_frames, abs=2)
    pa, _ = a.global_pose()
    pb, _ = b.global_pose()
    n = min(a.num_frames, (b.num_frames + 1) // 2)
    assert np.abs(pa[:n] - pb[::2][:n]).max() < 0.01
    assert math.isclose(a.duration_s, b.duration_s, rel_tol=0.01)


def _foot_pitch(m: Motion, side: int) -> np.ndarray:
    """Pitch of the foot segment (deg, + toes up) from its global rotation."""
    _, glob = m.global_pose()
    fwd = rot.quat_apply(glob[:, J["left_ankle"] + side], np.array([1.0, 0.0, 0.0]))
    return np.degrees(np.arcsin(np.clip(fwd[:, 2], -1.0, 1.0)))


def _min_ankle_height_in_swing(m: Motion, side: int) -> float:
    pos, _ = m.global_pose()
    z = pos[:, J["left_ankle"] + side, 2]
    runs = contact_runs(m.contact[:, side] < 0.5)[1:-1]
    return float(np.median([z[a : b + 1].max() - z[a] for a, b in runs]))


def test_shuffling_gait_is_flat_footed_low_and_stiff() -> None:
    normal = generate(_walk(0.7, cadence=125.0), SUBJECT)
    shuffle = _motion("shuffling")
    for side in (0, 1):
        assert np.median(_swing_knee_peaks(shuffle, side)) < np.median(
            _swing_knee_peaks(normal, side)) - 8.0
        assert np.ptp(_foot_pitch(shuffle, side)) < 0.75 * np.ptp(_foot_pitch(normal, side))
    assert _min_ankle_height_in_swing(shuffle, 0) < _min_ankle_height_in_swing(normal, 0)
    swing = [np.ptp(_heading_frame(x, x.global_pose()[0], J["left_wrist"])[60:-60])
             for x in (shuffle, normal)]
    assert swing[0] < 0.6 * swing[1]
    assert "pathology:shuffling" in shuffle.labels


def test_foot_roll_knee_flexion_and_arm_phase_follow_their_scales() -> None:
    base = _motion("walk_1.2")
    wide = _motion("wide_feet_roll")
    assert np.ptp(_foot_pitch(wide, 0)) > np.ptp(_foot_pitch(base, 0)) + 10.0
    assert np.median(_swing_knee_peaks(wide, 0)) > np.median(_swing_knee_peaks(base, 0)) + 4.0
    # arm_phase 0.3: the wrist's forward extreme comes about 0.3 of a step later
    def lag(m: Motion) -> float:
        x = _heading_frame(m, m.global_pose()[0], J["left_wrist"])
        strikes = _strikes(m, 1)[2:-2]  # the right heel strike: the left arm is forward
        peaks = [a + int(np.argmax(x[a - 20 : a + 40])) - 20 for a in strikes]
        return float(np.median(np.array(peaks) - np.array(strikes))) / m.fps
    step = 60.0 / natural_cadence(1.2, SUBJECT.height_m)
    assert lag(wide) - lag(base) == pytest.approx(0.3 * step, abs=0.07)
    with pytest.raises(ValueError, match="arm_phase"):
        GaitParams(arm_phase=0.9)
    with pytest.raises(ValueError, match="toe_off_scale"):
        GaitParams(toe_off_scale=3.0)


def test_drawn_gaits_follow_normative_speed_cadence_relations() -> None:
    rng = np.random.default_rng(0)
    rows = []
    for _ in range(600):
        subject = draw_subject(rng)
        g = draw_gait(rng, subject, None)
        step = g.speed * 60.0 / g.cadence
        assert 0.1 * subject.height_m / 1.7 <= step <= subject.height_m / 1.7 + 1e-9
        rows.append((g.speed, g.cadence, g.step_width, g.toe_out_deg, g.arm_phase))
    v, cad, width, toe, phase = np.array(rows).T
    comfy = (v >= 1.0) & (v <= 1.5)
    assert comfy.mean() > 0.4 and (v < 0.8).mean() > 0.1 and (v > 1.6).mean() > 0.05
    lo, hi = np.percentile(cad[comfy], [10, 90])
    assert lo > 90.0 and hi < 132.0 and hi - lo > 12.0  # ≈ 100–125 steps/min, a real spread
    assert 105.0 < np.median(cad[comfy]) < 118.0
    assert 0.08 < np.median(width) < 0.12 and np.ptp(width) > 0.12
    assert 3.0 < np.median(toe) < 9.0 and toe.min() < 0.0
    assert phase.min() < 0.0 < phase.max()
