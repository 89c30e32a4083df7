"""SMPL / AMASS .npz reader: axis conventions, pelvis offset, pose layouts, round trips."""

from __future__ import annotations

from functools import cache
from pathlib import Path

import numpy as np
import pytest

from services.body import rotations as rot
from services.body.skeleton import JOINT_INDEX, TEMPLATE_HEIGHT_M
from services.motion.activities import Stand, TurnInPlace, Walk
from services.motion.amass import (
    SMPL_PELVIS_REST,
    C,
    motion_to_smpl_params,
    read_smpl_npz,
)
from services.motion.clip import Motion
from services.motion.gait_params import GaitParams, Subject
from services.motion.procedural import generate

J = JOINT_INDEX


@cache
def _source(fps: float = 60.0) -> Motion:
    prog = [Stand(0.4), Walk(5, GaitParams(speed=1.1)), TurnInPlace(-100.0)]
    return generate(prog, Subject(1.68, 61.0), fps)


def test_c_is_the_documented_proper_permutation() -> None:
    v = np.array([0.1, 0.2, 0.3])  # SMPL: x left, y up, z forward
    np.testing.assert_allclose(C @ v, [0.3, 0.1, 0.2])  # ours: (v_z, v_x, v_y)
    assert np.linalg.det(C) == pytest.approx(1.0)


@pytest.mark.parametrize("up", ["y", "z"])
@pytest.mark.parametrize("layout", ["smpl72", "smplh156", "smplx165", "split"])
def test_round_trip_reproduces_joint_positions(tmp_path: Path, up: str, layout: str) -> None:
    m = _source(120.0)
    p = motion_to_smpl_params(m, up=up)
    T = m.num_frames
    arrays: dict[str, np.ndarray] = {"trans": p["trans"]}
    body = p["poses"][:, :66]
    if layout == "smpl72":
        arrays["poses"] = p["poses"]
        arrays["mocap_framerate"] = p["mocap_framerate"]
    elif layout == "smplh156":
        arrays["poses"] = np.concatenate([body, np.full((T, 90), 0.3)], axis=1)
        arrays["mocap_frame_rate"] = p["mocap_framerate"]
    elif layout == "smplx165":
        arrays["poses"] = np.concatenate([body, np.full((T, 99), -0.2)], axis=1)
        arrays["fps"] = p["mocap_framerate"]
    else:
        arrays["root_orient"], arrays["pose_body"] = body[:, :3], body[:, 3:66]
        arrays["mocap_framerate"] = p["mocap_framerate"]
    path = tmp_path / "clip.npz"
    np.savez(path, **arrays)
    back = read_smpl_npz(path, height_m=m.height_m, mass_kg=m.mass_kg, up=up)  # → 60 Hz
    assert back.fps == 60.0 and back.num_frames == (T + 1) // 2
    a, _ = m.global_pose()
    b, _ = back.global_pose()
    assert np.abs(a[::2][: back.num_frames] - b).max() < 1e-6
    # hand articulation is not ours to read: SMPL's hand joints stay at the identity
    assert np.abs(back.local_quat[:, J["left_hand"], 1:]).max() < 1e-12


def test_y_up_file_zero_pose_is_our_rest_pose_at_the_pelvis(tmp_path: Path) -> None:
    path = tmp_path / "rest.npz"
    trans = np.array([[0.5, 0.9, -1.0]] * 3)  # SMPL axes: x left, y up, z forward
    np.savez(path, poses=np.zeros((3, 72)), trans=trans, mocap_framerate=30.0)
    m = read_smpl_npz(path, fps=30.0)
    np.testing.assert_allclose(m.local_quat, rot.identity_quat((3, 24)), atol=1e-12)
    pelvis = C @ (trans[0] + SMPL_PELVIS_REST)
    np.testing.assert_allclose(m.root_pos[0], pelvis)
    assert m.root_pos[0, 0] == pytest.approx(-1.0 + SMPL_PELVIS_REST[2])  # SMPL z → our x
    assert m.height_m == pytest.approx(TEMPLATE_HEIGHT_M)


def test_z_up_amass_file_with_the_usual_root_flip_stands_upright(tmp_path: Path) -> None:
    """AMASS stores the body with root orientation ≈ R_x(90°): SMPL's up (y) becomes z."""
    T = 4
    poses = np.zeros((T, 156))
    poses[:, 0] = np.pi / 2
    trans = np.array([[1.0, 2.0, 0.95]] * T)
    path = tmp_path / "amass.npz"
    np.savez(path, poses=poses, trans=trans, mocap_framerate=120.0, betas=np.zeros(16))
    m = read_smpl_npz(path, up="z", fps=120.0)
    pos, glob = m.global_pose()
    up = rot.quat_apply(glob[0, 0], np.array([0.0, 0.0, 1.0]))
    fwd = rot.quat_apply(glob[0, 0], np.array([1.0, 0.0, 0.0]))
    np.testing.assert_allclose(up, [0, 0, 1], atol=1e-9)  # upright in the z-up world
    np.testing.assert_allclose(fwd, [0, -1, 0], atol=1e-9)  # R_x(90°) turns SMPL's +z to −y
    assert pos[0, J["head"], 2] > pos[0, J["pelvis"], 2] + 0.4
    assert pos[0, J["left_ankle"], 2] < pos[0, J["pelvis"], 2] - 0.7
    np.testing.assert_allclose(m.root_pos[0], trans[0] + SMPL_PELVIS_REST)


def test_height_scales_the_translation(tmp_path: Path) -> None:
    path = tmp_path / "rest.npz"
    trans = np.linspace([0, 0, 0], [0, 0, 3.0], 10)  # walking 3 m along SMPL's forward
    np.savez(path, poses=np.zeros((10, 72)), trans=trans, mocap_framerate=60.0)
    tall = read_smpl_npz(path, height_m=2.0)
    ref = read_smpl_npz(path)
    travel = tall.root_pos[-1, 0] - tall.root_pos[0, 0]
    assert travel == pytest.approx(3.0 * 2.0 / TEMPLATE_HEIGHT_M)
    assert ref.root_pos[-1, 0] - ref.root_pos[0, 0] == pytest.approx(3.0)


@pytest.mark.parametrize(
    "arrays, message",
    [
        ({"poses": np.zeros((5, 72)), "mocap_framerate": 30.0}, "trans"),
        ({"poses": np.zeros((5, 72)), "trans": np.zeros((5, 3))}, "frame rate"),
        ({"poses": np.zeros((5, 70)), "trans": np.zeros((5, 3)), "fps": 30.0}, "poses has shape"),
        ({"trans": np.zeros((5, 3)), "fps": 30.0}, "no pose"),
        ({"poses": np.zeros((5, 72)), "trans": np.zeros((4, 3)), "fps": 30.0}, "trans has shape"),
        ({"poses": np.zeros((5, 72)), "trans": np.zeros((5, 3)), "fps": -1.0}, "must be > 0"),
    ],
)
def test_bad_files_raise_clear_errors(tmp_path: Path, arrays: dict, message: str) -> None:
    path = tmp_path / "bad.npz"
    np.savez(path, **arrays)
    with pytest.raises(ValueError, match=message):
        read_smpl_npz(path)


def test_up_must_be_y_or_z(tmp_path: Path) -> None:
    path = tmp_path / "rest.npz"
    np.savez(path, poses=np.zeros((2, 72)), trans=np.zeros((2, 3)), fps=30.0)
    with pytest.raises(ValueError, match="up="):
        read_smpl_npz(path, up="x")
