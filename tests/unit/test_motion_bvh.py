"""BVH reader/writer: round trips, other naming and rest-pose conventions, channel orders."""

from __future__ import annotations

from functools import cache
from pathlib import Path

import numpy as np
import pytest
from bvh_text import bvh_text

from services.body import rotations as rot
from services.body.skeleton import JOINT_INDEX, NUM_JOINTS, PARENTS
from services.formats.bvh import (
    bvh_global_rotations,
    euler_angles,
    parse_bvh,
    read_bvh,
    write_bvh,
)
from services.motion.activities import Stand, TurnInPlace, Walk
from services.motion.clip import Motion
from services.motion.gait_params import GaitParams, Subject
from services.motion.procedural import generate

J = JOINT_INDEX


@cache
def _source(fps: float = 60.0) -> Motion:
    prog = [Stand(0.4), Walk(5, GaitParams(speed=1.3)), TurnInPlace(120.0)]
    return generate(prog, Subject(1.82, 80.0), fps)


@pytest.mark.parametrize("up", ["y", "z"])
@pytest.mark.parametrize("units", ["cm", "m", "inch"])
@pytest.mark.parametrize("names", ["smpl", "mixamo"])
def test_round_trip_reproduces_joint_positions(
    tmp_path: Path, up: str, units: str, names: str
) -> None:
    m = _source()
    path = tmp_path / "walk.bvh"
    write_bvh(m, path, up=up, units=units, names=names)
    back = read_bvh(path)
    assert back.num_frames == m.num_frames and back.fps == 60.0
    assert back.height_m == pytest.approx(m.height_m, abs=1e-4)
    a, _ = m.global_pose()
    b, _ = back.global_pose()
    assert np.abs(a - b).max() <= 0.01
    assert np.abs(a - b).max() <= 1e-4  # in fact exact up to the file's 6 decimals


def test_height_rescales_the_root_translation(tmp_path: Path) -> None:
    m = _source()
    path = tmp_path / "walk.bvh"
    write_bvh(m, path)
    small = read_bvh(path, height_m=1.5, mass_kg=55.0)
    assert small.height_m == 1.5 and small.mass_kg == 55.0
    ratio = 1.5 / m.height_m
    np.testing.assert_allclose(small.root_pos, m.root_pos * ratio, atol=1e-5)
    np.testing.assert_allclose(small.local_quat, m.local_quat, atol=1e-5)


# --- a CMU-style file: other names, extra joints, an A-pose rest, y-up, cm, 120 fps ----------

_CMU = {  # SMPL joint → CMU name
    0: "Hips",
    1: "LeftUpLeg",
    4: "LeftLeg",
    7: "LeftFoot",
    10: "LeftToeBase",
    2: "RightUpLeg",
    5: "RightLeg",
    8: "RightFoot",
    11: "RightToeBase",
    3: "LowerBack",
    6: "Spine",
    9: "Spine1",
    12: "Neck",
    15: "Head",
    13: "LeftShoulder",
    16: "LeftArm",
    18: "LeftForeArm",
    20: "LeftHand",
    14: "RightShoulder",
    17: "RightArm",
    19: "RightForeArm",
    21: "RightHand",
}
_Y_UP = np.array([[0.0, 1, 0], [0, 0, 1], [1, 0, 0]])  # ours → SMPL's y-up axes


def _cmu_bvh(m: Motion, a_pose_deg: float) -> str:
    """m as a CMU-named BVH whose rest pose holds the arms a_pose_deg below horizontal, with
    extra joints (hip bones, Neck1, finger stubs) the reader must step over."""
    skel = m.skeleton
    T = m.num_frames
    _, glob = m.global_pose()
    # rest alignment of each SMPL joint's BVH bone: the arm chains rotated down
    align = [rot.identity_quat() for _ in range(NUM_JOINTS)]
    for side, joints in ((1.0, (16, 18, 20, 22)), (-1.0, (17, 19, 21, 23))):
        qa = rot.axis_angle_to_quat(np.array([-side * np.radians(a_pose_deg), 0.0, 0.0]))
        for j in joints:
            align[j] = qa
    nodes: list[dict] = []  # name, parent node, offset (ours), global rotation (T, 4)

    def add(name: str, parent: int, offset: np.ndarray, g: np.ndarray) -> int:
        nodes.append({"name": name, "parent": parent, "offset": offset, "glob": g})
        return len(nodes) - 1

    index = {0: add("Hips", -1, np.zeros(3), glob[:, 0])}
    order = sorted(range(1, NUM_JOINTS), key=lambda j: (len(_chain(j)), j))
    for j in order:
        p = PARENTS[j]
        off = rot.quat_apply(align[p], skel.offsets[j])  # the parent's bone in the BVH rest
        g_parent = nodes[index[p]]["glob"] if p in index else None
        if j in (1, 2):  # CMU's short hip bones carry half of the offset
            stub = add(("L" if j == 1 else "R") + "HipJoint", index[0], off / 2, glob[:, 0])
            index[j] = add(_CMU[j], stub, off / 2, _bvh_glob(glob[:, j], align[j]))
        elif j == 15:
            stub = add("Neck1", index[12], off / 2, g_parent)
            index[j] = add("Head", stub, off / 2, _bvh_glob(glob[:, j], align[j]))
        elif j in (22, 23):
            add(("Left" if j == 22 else "Right") + "Fingers", index[p], off, g_parent)
        else:
            index[j] = add(_CMU[j], index[p], off, _bvh_glob(glob[:, j], align[j]))
    add("Tail", index[0], np.array([-0.1, 0.0, 0.0]), glob[:, 0])  # unknown: ignored
    return _bvh_text(nodes, m.root_pos, m.fps, T)


def _chain(j: int) -> list[int]:
    out = []
    while j > 0:
        j = PARENTS[j]
        out.append(j)
    return out


def _bvh_glob(q: np.ndarray, align: np.ndarray) -> np.ndarray:
    return rot.quat_mul(q, rot.quat_conj(np.broadcast_to(align, q.shape)))


def _bvh_text(nodes: list[dict], root: np.ndarray, fps: float, T: int) -> str:
    qM = rot.matrix_to_quat(_Y_UP)
    angles = []
    for i, n in enumerate(nodes):
        parent_g = nodes[n["parent"]]["glob"] if i else rot.identity_quat((T,))
        local = rot.quat_mul(rot.quat_conj(parent_g), n["glob"])
        local = rot.quat_mul(rot.quat_mul(qM, local), rot.quat_conj(qM))
        angles.append(np.degrees(euler_angles(local, "ZXY")))
    pos = root @ _Y_UP.T * 100.0
    return bvh_text([n["name"] for n in nodes], [n["parent"] for n in nodes],
                    [_Y_UP @ n["offset"] * 100.0 for n in nodes], angles, pos[:, [2, 0, 1]], fps,
                    rotation="Zrotation Xrotation Yrotation",
                    root_channels="6 Zposition Xposition Yposition", end_site="0 0 5", decimals=5)


@pytest.mark.parametrize("a_pose_deg", [0.0, 45.0])
def test_cmu_names_a_pose_y_up_and_resampling(tmp_path: Path, a_pose_deg: float) -> None:
    m = _source(120.0)
    path = tmp_path / "cmu.bvh"
    path.write_text(_cmu_bvh(m, a_pose_deg))
    back = read_bvh(path, fps=60.0)
    assert back.num_frames == (m.num_frames + 1) // 2
    assert back.height_m == pytest.approx(m.height_m, abs=1e-3)
    a, _ = m.global_pose()
    b, _ = back.global_pose()
    err = np.abs(a[::2][: back.num_frames] - b).max()
    assert err <= 0.01, f"{err * 1000:.1f} mm"


def test_a_pose_rest_is_not_mistaken_for_the_motion(tmp_path: Path) -> None:
    """With the A-pose rest the arm channels differ from the T-pose file's, yet the arms end up
    in the same place: the transfer is relative to each skeleton's rest pose."""
    m = _source(120.0)
    t_path, a_path = tmp_path / "t.bvh", tmp_path / "a.bvh"
    t_path.write_text(_cmu_bvh(m, 0.0))
    a_path.write_text(_cmu_bvh(m, 45.0))
    t_data, a_data = parse_bvh(t_path.read_text()), parse_bvh(a_path.read_text())
    assert np.abs(t_data.values - a_data.values).max() > 20.0  # degrees of difference
    t_pos, _ = read_bvh(t_path).global_pose()
    a_pos, _ = read_bvh(a_path).global_pose()
    assert np.abs(t_pos - a_pos).max() < 0.005


def test_missing_smpl_joints_get_identity_and_unknown_joints_are_ignored(tmp_path: Path) -> None:
    text = _cmu_bvh(_source(), 0.0)
    data = parse_bvh(text)
    assert any(j.name == "Tail" for j in data.joints)
    # drop the arms: keep joints up to the collars, cut the shoulders' subtrees
    keep = _without(text, ("LeftArm", "RightArm"))
    path = tmp_path / "no_arms.bvh"
    path.write_text(keep)
    back = read_bvh(path)
    for name in ("left_shoulder", "right_shoulder", "left_elbow", "right_wrist"):
        np.testing.assert_allclose(
            back.local_quat[:, J[name]], rot.identity_quat((back.num_frames,)), atol=1e-12
        )
    a, _ = _source().global_pose()
    b, _ = back.global_pose()
    legs = [J[n] for n in ("left_knee", "right_ankle", "left_foot", "head", "left_collar")]
    assert np.abs(a[:, legs] - b[:, legs]).max() < 0.01


def _without(text: str, names: tuple[str, ...]) -> str:
    """BVH text with the subtrees of the named joints (and their channels) removed."""
    data = parse_bvh(text)
    drop: set[int] = set()
    for i, j in enumerate(data.joints):
        if j.name in names or j.parent in drop:
            drop.add(i)
    cols = data.channel_columns()
    keep_cols = [c for i, cs in enumerate(cols) if i not in drop for c in cs]
    head, _, _ = text.partition("MOTION")
    out, depth, skipping = [], 0, -1
    for line in head.splitlines():
        word = line.strip().split(" ")[0]
        if word == "JOINT" and line.strip().split(" ", 1)[1] in names and skipping < 0:
            skipping = depth
        if word in ("ROOT", "JOINT", "End"):
            depth += 1
        if skipping < 0:
            out.append(line)
        if word == "}":
            depth -= 1
            if depth == skipping:
                skipping = -1
    vals = data.values[:, keep_cols]
    out += ["MOTION", f"Frames: {vals.shape[0]}", f"Frame Time: {data.frame_time:.8f}"]
    out += [" ".join(f"{v:.5f}" for v in row) for row in vals]
    return "\n".join(out) + "\n"


def test_channel_order_is_the_listed_order() -> None:
    text = """HIERARCHY
ROOT Hips
{
  OFFSET 0 0 0
  CHANNELS 6 Yposition Xposition Zposition Zrotation Yrotation Xrotation
  JOINT Chest
  {
    OFFSET 0 10 0
    CHANNELS 3 Xrotation Zrotation Yrotation
    End Site
    {
      OFFSET 0 5 0
    }
  }
}
MOTION
Frames: 1
Frame Time: 0.01
1 2 3 30 20 10 -40 25 15
"""
    data = parse_bvh(text)
    glob, pos = bvh_global_rotations(data)

    def m(axis: str, deg: float) -> np.ndarray:
        c, s = np.cos(np.radians(deg)), np.sin(np.radians(deg))
        return {
            "X": np.array([[1, 0, 0], [0, c, -s], [0, s, c]]),
            "Y": np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]]),
            "Z": np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]]),
        }[axis]

    root = m("Z", 30) @ m("Y", 20) @ m("X", 10)
    chest = root @ m("X", -40) @ m("Z", 25) @ m("Y", 15)
    np.testing.assert_allclose(rot.quat_to_matrix(glob[0, 0]), root, atol=1e-12)
    np.testing.assert_allclose(rot.quat_to_matrix(glob[0, 1]), chest, atol=1e-12)
    np.testing.assert_allclose(pos[0, 0], [2, 1, 3])
    np.testing.assert_allclose(pos[0, 1], np.array([2, 1, 3]) + root @ [0, 10, 0], atol=1e-12)


@pytest.mark.parametrize("order", ["XYZ", "YZX", "ZXY"])
def test_euler_angles_compose_back(order: str) -> None:
    q = rot.quat_normalize(np.random.default_rng(1).normal(size=(50, 4)))
    e = euler_angles(q, order)
    axes = {"X": 0, "Y": 1, "Z": 2}
    back = rot.identity_quat((50,))
    for k in range(3):
        aa = np.zeros((50, 3))
        aa[:, axes[order[k]]] = e[:, k]
        back = rot.quat_mul(back, rot.axis_angle_to_quat(aa))
    assert rot.quat_geodesic(q, back).max() < 1e-9


@pytest.mark.parametrize(
    "broken, message",
    [
        ("HIERARCHY\nROOT Hips\n{\n OFFSET 0 0\n", "OFFSET"),
        ("HIERARCHY\nROOT Hips\n{\nOFFSET 0 0 0\nCHANNELS 1 Wrotation\n}\nMOTION\n", "channel"),
        (
            "HIERARCHY\nROOT Hips\n{\nOFFSET 0 0 0\nCHANNELS 1 Xrotation\n}\nMOTION\nFrames: 2\n"
            "Frame Time: 0.1\n1\n",
            "MOTION has 1 values",
        ),
        (
            "HIERARCHY\nROOT Hips\n{\nOFFSET 0 0 0\nCHANNELS 1 Xrotation\n}\nMOTION\nFrames: 1\n"
            "Frame Time: 0\n1\n",
            "Frame Time",
        ),
        ("MOTION\n", "HIERARCHY"),
    ],
)
def test_malformed_files_raise_clear_errors(broken: str, message: str) -> None:
    with pytest.raises(ValueError, match=message):
        parse_bvh(broken)


def test_skeleton_without_hips_cannot_be_oriented(tmp_path: Path) -> None:
    path = tmp_path / "odd.bvh"
    path.write_text(
        "HIERARCHY\nROOT Thing\n{\nOFFSET 0 0 0\nCHANNELS 3 Xrotation Yrotation "
        "Zrotation\nEnd Site\n{\nOFFSET 0 1 0\n}\n}\nMOTION\nFrames: 1\n"
        "Frame Time: 0.1\n0 0 0\n"
    )
    with pytest.raises(ValueError, match="hip"):
        read_bvh(path)


def test_writer_rejects_bad_options(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match="up"):
        write_bvh(_source(), tmp_path / "x.bvh", up="x")
    with pytest.raises(ValueError, match="units"):
        write_bvh(_source(), tmp_path / "x.bvh", units="furlong")
