"""BVH skeleton naming conventions: a walk written with CMU, Mixamo, Unity/Mecanim (prefixed and
suffixed), LAFAN1 (names and its folded rest pose) or a rig only a user's mapping file explains
is read back onto the SMPL tree with the source's joint positions."""

from __future__ import annotations

from functools import cache
from pathlib import Path

import numpy as np
import pytest
from bvh_text import bvh_text

from services.body import rotations as rot
from services.body.skeleton import JOINT_NAMES, NUM_JOINTS, PARENTS
from services.formats.bvh import euler_angles, joint_map, parse_bvh, read_bvh, write_bvh
from services.motion.activities import Stand, Walk
from services.motion.clip import Motion
from services.motion.gait_params import GaitParams, Subject
from services.motion.procedural import generate

_Y_UP = np.array([[0.0, 1, 0], [0, 0, 1], [1, 0, 0]])  # ours → y-up file axes


@cache
def _walk() -> Motion:
    return generate([Stand(0.5), Walk(4, GaitParams(speed=1.2))], Subject(1.74, 72.0), 60.0)


def _names(side_names: dict[str, str], central: dict[str, str], hand: str) -> dict[str, str]:
    """SMPL joint name → a convention's name; side_names use {S} for Left/Right-style words
    and {s} for L/R letters."""
    out = dict(central)
    for smpl_side, big, small in (("left", "Left", "L"), ("right", "Right", "R")):
        for part, pattern in side_names.items():
            out[f"{smpl_side}_{part}"] = pattern.format(S=big, s=small)
        out[f"{smpl_side}_hand"] = hand.format(S=big, s=small)
    return out


CONVENTIONS = {
    "cmu": _names({"hip": "{S}UpLeg", "knee": "{S}Leg", "ankle": "{S}Foot", "foot": "{S}ToeBase",
                   "collar": "{S}Shoulder", "shoulder": "{S}Arm", "elbow": "{S}ForeArm",
                   "wrist": "{S}Hand"},
                  {"pelvis": "Hips", "spine1": "LowerBack", "spine2": "Spine", "spine3": "Spine1",
                   "neck": "Neck", "head": "Head"}, "{S}HandIndex1"),
    "mixamo": _names({"hip": "mixamorig:{S}UpLeg", "knee": "mixamorig:{S}Leg",
                      "ankle": "mixamorig:{S}Foot", "foot": "mixamorig:{S}ToeBase",
                      "collar": "mixamorig:{S}Shoulder", "shoulder": "mixamorig:{S}Arm",
                      "elbow": "mixamorig:{S}ForeArm", "wrist": "mixamorig:{S}Hand"},
                     {"pelvis": "mixamorig:Hips", "spine1": "mixamorig:Spine",
                      "spine2": "mixamorig:Spine1", "spine3": "mixamorig:Spine2",
                      "neck": "mixamorig:Neck", "head": "mixamorig:Head"},
                     "mixamorig:{S}HandIndex1"),
    "mecanim_suffix": _names({"hip": "UpperLeg_{s}", "knee": "LowerLeg_{s}", "ankle": "Foot_{s}",
                              "foot": "Toes_{s}", "collar": "Shoulder_{s}",
                              "shoulder": "UpperArm_{s}", "elbow": "LowerArm_{s}",
                              "wrist": "Hand_{s}"},
                             {"pelvis": "Hips", "spine1": "Spine", "spine2": "Chest",
                              "spine3": "UpperChest", "neck": "Neck", "head": "Head"},
                             "Index_Proximal_{s}"),
    "mecanim_prefix": _names({"hip": "{S}UpperLeg", "knee": "{S}LowerLeg", "ankle": "{S}Foot",
                              "foot": "{S}Toes", "collar": "{S}Shoulder",
                              "shoulder": "{S}UpperArm", "elbow": "{S}LowerArm",
                              "wrist": "{S}Hand"},
                             {"pelvis": "Hips", "spine1": "Spine", "spine2": "Chest",
                              "spine3": "UpperChest", "neck": "Neck", "head": "Head"},
                             "{S}IndexProximal"),
}


def _renamed(text: str, names: dict[str, str]) -> str:
    out = []
    for line in text.splitlines():
        word, _, rest = line.strip().partition(" ")
        if word in ("ROOT", "JOINT") and rest in names:
            line = line.replace(f"{word} {rest}", f"{word} {names[rest]}")
        out.append(line)
    return "\n".join(out) + "\n"


def _positions_error(path: Path, **kw) -> float:
    back = read_bvh(path, **kw)
    a, _ = _walk().global_pose()
    b, _ = back.global_pose()
    return float(np.abs(a - b).max())


@pytest.mark.parametrize("convention", list(CONVENTIONS))
def test_convention_reads_back_the_walk(convention: str, tmp_path: Path) -> None:
    src = tmp_path / "smpl.bvh"
    write_bvh(_walk(), src, up="y", units="cm")
    names = CONVENTIONS[convention]
    path = tmp_path / f"{convention}.bvh"
    path.write_text(_renamed(src.read_text(), names))
    data = parse_bvh(path.read_text())
    mapping = joint_map(data)
    by_name = {data.joints[b].name: JOINT_NAMES[j] for j, b in mapping.items()}
    for smpl in ("pelvis", "left_hip", "right_knee", "left_ankle", "right_foot", "left_collar",
                 "right_shoulder", "left_elbow", "right_wrist", "neck", "head"):
        assert by_name[names[smpl]] == smpl, (convention, smpl)
    assert _positions_error(path) < 1e-3


def test_mecanim_names_no_longer_stop_on_the_hips(tmp_path: Path) -> None:
    """The issue's case: a walk with UpperLeg_L / LowerLeg_L / Foot_L / UpperArm_L names."""
    src = tmp_path / "smpl.bvh"
    write_bvh(_walk(), src)
    path = tmp_path / "mecanim.bvh"
    path.write_text(_renamed(src.read_text(), CONVENTIONS["mecanim_suffix"]))
    back = read_bvh(path)
    assert back.height_m == pytest.approx(_walk().height_m, abs=1e-3)


# --- LAFAN1: its names, and a rest pose with every bone along its joint's +x ----------------

LAFAN1 = _names({"hip": "{S}UpLeg", "knee": "{S}Leg", "ankle": "{S}Foot", "foot": "{S}Toe",
                 "collar": "{S}Shoulder", "shoulder": "{S}Arm", "elbow": "{S}ForeArm",
                 "wrist": "{S}Hand"},
                {"pelvis": "Hips", "spine1": "Spine", "spine2": "Spine1", "spine3": "Spine2",
                 "neck": "Neck", "head": "Head"}, "{S}HandEnd")
_BONE_CHILD = {0: 3, 3: 6, 6: 9, 9: 12, 12: 15, 13: 16, 14: 17}  # trunk and collars


def _min_rot(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    a, b = a / np.linalg.norm(a), b / np.linalg.norm(b)
    axis = np.cross(a, b)
    s = np.linalg.norm(axis)
    if s < 1e-9:
        return rot.identity_quat() if a @ b > 0 else rot.axis_angle_to_quat(np.array([0, 0, np.pi]))
    return rot.axis_angle_to_quat(axis / s * np.arctan2(s, a @ b))


def _lafan1_bvh(m: Motion, seed: int = 3) -> str:
    """m as a LAFAN1-style BVH (y up, cm, ZYX channels): each joint's rest frame turns the
    SMPL segment so its bone lies along +x, with a random twist about it."""
    rng = np.random.default_rng(seed)
    skel = m.skeleton
    _, glob = m.global_pose()
    T = m.num_frames
    qM = rot.matrix_to_quat(_Y_UP)
    glob_f = rot.quat_mul(rot.quat_mul(qM, glob), rot.quat_conj(qM))  # file axes
    kids = {j: [c for c in range(NUM_JOINTS) if PARENTS[c] == j] for j in range(NUM_JOINTS)}
    align = []
    for j in range(NUM_JOINTS):
        child = _BONE_CHILD.get(j, kids[j][0] if kids[j] else None)
        if child is None:
            align.append(align[PARENTS[j]])
            continue
        twist = rot.axis_angle_to_quat(np.array([rng.uniform(-np.pi, np.pi), 0.0, 0.0]))
        align.append(rot.quat_mul(twist, _min_rot(_Y_UP @ skel.offsets[child], np.eye(3)[0])))
    glob_b = [rot.quat_mul(glob_f[:, j], rot.quat_conj(np.broadcast_to(align[j], (T, 4))))
              for j in range(NUM_JOINTS)]
    offsets = [rot.quat_apply(align[PARENTS[j]], _Y_UP @ skel.offsets[j]) * 100 if j
               else np.zeros(3) for j in range(NUM_JOINTS)]
    parent = [glob_b[PARENTS[j]] if j else rot.identity_quat((T,)) for j in range(NUM_JOINTS)]
    # ZYX intrinsic = the XYZ angles of the reversed order: q = Rz·Ry·Rx
    angles = [_zyx_degrees(rot.quat_mul(rot.quat_conj(parent[j]), glob_b[j]))
              for j in range(NUM_JOINTS)]
    return bvh_text([LAFAN1[JOINT_NAMES[j]] for j in range(NUM_JOINTS)], list(PARENTS), offsets,
                    angles, m.root_pos @ _Y_UP.T * 100, m.fps,
                    rotation="Zrotation Yrotation Xrotation",
                    root_channels="6 Xposition Yposition Zposition", end_site="5 0 0", decimals=6)


def _zyx_degrees(q: np.ndarray) -> np.ndarray:
    """Angles (z, y, x) in degrees with q = Rz(a)·Ry(b)·Rx(c): the cyclic order ZXY does not
    give it, so take the XYZ angles of the inverse and negate them in reverse."""
    xyz = euler_angles(rot.quat_conj(q), "XYZ")  # q⁻¹ = Rx(-c)·Ry(-b)·Rz(-a)
    return np.degrees(-xyz[:, ::-1])


def test_lafan1_names_and_folded_rest_pose(tmp_path: Path) -> None:
    path = tmp_path / "lafan1.bvh"
    path.write_text(_lafan1_bvh(_walk()))
    data = parse_bvh(path.read_text())
    rest = data.rest_positions()
    at = {j.name: rest[i] for i, j in enumerate(data.joints)}
    leg = at["LeftFoot"] - at["LeftUpLeg"]
    assert leg[0] > 0.99 * np.linalg.norm(leg)  # the folded rest: the leg lies along +x
    assert _positions_error(path, height_m=_walk().height_m) < 1e-3
    back = read_bvh(path)
    assert back.height_m == pytest.approx(_walk().height_m, rel=0.01)


# --- a rig only the user's mapping explains ---------------------------------------------------

def test_user_mapping_file(tmp_path: Path) -> None:
    src = tmp_path / "smpl.bvh"
    write_bvh(_walk(), src)
    odd = {n: f"jnt_{k:02d}" for k, n in enumerate(JOINT_NAMES)}
    path = tmp_path / "rig.bvh"
    path.write_text(_renamed(src.read_text(), odd))
    with pytest.raises(ValueError, match="hip"):
        read_bvh(path)
    mapping = tmp_path / "rig.yaml"
    mapping.write_text("name: studio rig\njoints:\n" + "".join(
        f"  {n}: [missing_{k}, {odd[n]}]\n" for k, n in enumerate(JOINT_NAMES)))
    assert _positions_error(path, mapping=mapping) < 1e-3
    mapping.write_text("joints:\n  left_thigh: jnt_01\n")
    with pytest.raises(ValueError, match="'left_thigh' is not an SMPL joint"):
        read_bvh(path, mapping=mapping)
    mapping.write_text("joints:\n  left_hip: nowhere\n")
    with pytest.raises(ValueError, match="left_hip \\(nowhere\\) is not a joint of the file"):
        read_bvh(path, mapping=mapping)
