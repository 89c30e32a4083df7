"""BVH joint names → SMPL joints, for the common skeleton naming conventions, or from a user's
mapping file.

Conventions recognised by name (case, separators and namespace prefixes such as
"mixamorig:" or "Armature|" ignored):
* CMU / Mixamo / LAFAN1: side as a prefix — LeftUpLeg, LeftLeg, LeftFoot, LeftToeBase /
  LeftToe, LeftShoulder, LeftArm, LeftForeArm, LeftHand (mixamorig:LeftUpLeg; LAFAN1 adds
  nothing new by name, but its rest pose is not a standing one: see rest.py);
* Unity / Mecanim humanoid: LeftUpperLeg, LeftLowerLeg, LeftUpperArm, LeftLowerArm, LeftToes,
  and the suffixed exporters' UpperLeg_L, LowerLeg_L, Foot_L, Toes_L, Shoulder_L, UpperArm_L,
  LowerArm_L, Hand_L (also ".L", " L", "_Left"); Chest / UpperChest are spine joints;
* Blender rigify-style thigh.L, shin.L, upper_arm.L, forearm.L; Xsens-style RightHip,
  RightKnee, RightAnkle; SMPL's own names.
Spine joints between the pelvis and the neck are matched by their place in the chain.

A mapping file (YAML, like the marker sets) names, per SMPL joint, the BVH joint (or a list of
candidates, the first present wins):

    name: my_rig
    joints:
      pelvis: Root
      left_hip: [thigh_l, L_Thigh]
      ...

Joints it does not name are found by the conventions above.
"""

from __future__ import annotations

import re
from pathlib import Path
from typing import Any

from services.body.skeleton import JOINT_INDEX, JOINT_NAMES
from services.yaml_files import read_yaml

# Part of a sided name (side removed, normalised) → SMPL joint part.
_SIDED = {
    "hip": ("upleg", "upperleg", "thigh", "hip", "femur"),
    "knee": ("leg", "lowerleg", "shin", "knee", "calf", "tibia"),
    "ankle": ("foot", "ankle"),
    "foot": ("toebase", "toe", "toes", "footend", "ball"),
    "collar": ("shoulder", "collar", "clavicle"),
    "shoulder": ("arm", "upperarm", "humerus"),
    "elbow": ("forearm", "lowerarm", "elbow", "radius"),
    "wrist": ("hand", "wrist"),
}
_CENTRAL = {"hips": "pelvis", "hip": "pelvis", "pelvis": "pelvis", "root": "pelvis",
            "neck": "neck", "head": "head"}
_SPINE = ("spine1", "spine2", "spine3")
_SIDE_SUFFIX = re.compile(r"^(?P<part>.+?)[\s_\-.](?P<side>l|r|left|right)$", re.IGNORECASE)


def normalise_name(name: str) -> str:
    """Lower case, without namespace prefixes ("mixamorig:", "Armature|") and separators."""
    base = re.split(r"[:|]", name)[-1]
    return re.sub(r"[\s_\-.]", "", base).lower()


def _build_name_map() -> dict[str, int]:
    out: dict[str, int] = {k: JOINT_INDEX[v] for k, v in _CENTRAL.items()}
    for part, names in _SIDED.items():
        for side, prefixes in (("left", ("left", "l")), ("right", ("right", "r"))):
            for pre in prefixes:
                for n in names:
                    out.setdefault(pre + n, JOINT_INDEX[f"{side}_{part}"])
    return out


NAME_MAP = _build_name_map()


def smpl_joint_of(name: str) -> int | None:
    """The SMPL joint a BVH joint name stands for by convention (None: unknown)."""
    k = NAME_MAP.get(normalise_name(name))
    if k is not None:
        return k
    base = re.split(r"[:|]", name)[-1].strip()
    m = _SIDE_SUFFIX.match(base)
    if m is None:
        return None
    side = "left" if m["side"].lower().startswith("l") else "right"
    part = re.sub(r"[\s_\-.]", "", m["part"]).lower()
    for smpl_part, names in _SIDED.items():
        if part in names:
            return JOINT_INDEX[f"{side}_{smpl_part}"]
    return None


def load_mapping(path: str | Path) -> dict[int, list[str]]:
    """A user mapping file (see the module docstring): SMPL joint index → BVH name
    candidates. Raises ValueError naming the file and the bad entry."""
    p = Path(path)
    if not p.is_file():
        raise ValueError(f"BVH mapping {p}: no such file")
    d = read_yaml(p, ValueError, f"BVH mapping {p}")
    joints = d.get("joints") if isinstance(d, dict) else None
    if not isinstance(joints, dict) or not joints:
        raise ValueError(f"BVH mapping {p}: needs a 'joints' mapping of SMPL joint → BVH "
                         "joint name(s)")
    out: dict[int, list[str]] = {}
    for k, v in joints.items():
        if k not in JOINT_INDEX:
            raise ValueError(f"BVH mapping {p}: {k!r} is not an SMPL joint (one of "
                             + ", ".join(JOINT_NAMES) + ")")
        names = v if isinstance(v, list) else [v]
        if not names or not all(isinstance(n, str) and n for n in names):
            raise ValueError(f"BVH mapping {p}: {k}: give a BVH joint name or a list of them")
        out[JOINT_INDEX[k]] = names
    return out


def joint_map(names: list[str], parents: list[int],
              user: dict[int, list[str]] | None = None,
              source: Any = "BVH") -> dict[int, int]:
    """SMPL joint index → BVH joint index: the user's mapping first, then SMPL's own names (a
    file using 12 or more of them), then the conventions; spine joints by chain position."""
    out: dict[int, int] = {}
    index = {n: i for i, n in enumerate(names)}
    for smpl, cands in (user or {}).items():
        hit = next((index[c] for c in cands if c in index), None)
        if hit is None:
            raise ValueError(f"{source}: the mapping's {JOINT_NAMES[smpl]} ({', '.join(cands)}) "
                             "is not a joint of the file (it has " + ", ".join(names) + ")")
        out[smpl] = hit
    exact = {n.lower(): i for i, n in enumerate(names)}
    if sum(n in exact for n in JOINT_NAMES) >= 12:
        for n in JOINT_NAMES:
            if n in exact:
                out.setdefault(JOINT_INDEX[n], exact[n])
        return out
    taken = set(out.values())
    for i, n in enumerate(names):
        k = smpl_joint_of(n)
        if k is not None and k not in out and i not in taken:
            out[k] = i
            taken.add(i)
    if 0 not in out:
        out[0] = 0  # the root stands in for the pelvis
    top = out.get(JOINT_INDEX["neck"], out.get(JOINT_INDEX["head"]))
    spine = [JOINT_INDEX[s] for s in _SPINE]
    if top is not None and not any(s in out for s in spine):
        chain = []
        p = parents[top]
        while p >= 0 and p != out[0]:
            chain.append(p)
            p = parents[p]
        chain = chain[::-1] if p == out[0] else []
        picks = {1: (0, None, None), 2: (0, None, 1)}.get(len(chain), (0, len(chain) // 2, -1))
        for smpl_joint, k in zip(spine, picks, strict=True):
            if chain and k is not None:
                out[smpl_joint] = chain[k]
    return out
