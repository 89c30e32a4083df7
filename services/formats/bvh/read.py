"""Reading BVH motion files: any common skeleton onto the SMPL tree.

Reading parses HIERARCHY/MOTION with any channel order (the rotation channels, in the order
listed, compose as intrinsic rotations: R = R_c1 · R_c2 · R_c3), then retargets by joint
NAMES (CMU, Mixamo, Unity/Mecanim, LAFAN1, Blender, Xsens-style and SMPL names, or a user's
YAML mapping: `names`). Each SMPL joint takes the
GLOBAL rotation of its BVH joint relative to that joint's rest pose, times a rest alignment
carrying the SMPL bone onto the BVH rest bone's direction for the limbs, so T-pose, A-pose and
other rest conventions all land right. The BVH world's up and left axes come from its rest
skeleton (head above the feet, left hip on the left), so y-up and z-up files both convert to
our z-up world; a rest pose that does not stand (LAFAN1) takes both from the motion
(`rest`). Root translation is scaled by the height ratio; units (m, cm, mm, inches) are
inferred from the skeleton's size. SMPL joints without a BVH joint keep the identity; BVH
joints without an SMPL joint are ignored. The result is resampled to `fps`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from services.body import rotations as rot
from services.body.skeleton import (
    ANKLE_HEIGHT_FRAC,
    HEAD_TOP_FRAC,
    JOINT_INDEX,
    NUM_JOINTS,
    PARENTS,
    Skeleton,
    local_from_global,
)
from services.formats.bvh import names as bvh_names
from services.formats.bvh import rest as bvh_rest
from services.formats.bvh.write import UNITS_M
from services.motion.clip import Motion
from services.motion.resample import resample

_AXES = {"X": 0, "Y": 1, "Z": 2}

# SPINE joints are matched by position in the chain from the pelvis to the neck.
SPINE = (JOINT_INDEX["spine1"], JOINT_INDEX["spine2"], JOINT_INDEX["spine3"])
# Joints whose rest bone direction is aligned to the BVH's (the limbs), with the SMPL child
# that defines the bone.
ALIGNED = {
    JOINT_INDEX[f"{s}_{p}"]: JOINT_INDEX[f"{s}_{c}"]
    for s in ("left", "right")
    for p, c in (
        ("hip", "knee"),
        ("knee", "ankle"),
        ("collar", "shoulder"),
        ("shoulder", "elbow"),
        ("elbow", "wrist"),
        ("wrist", "hand"),
    )
}
@dataclass
class BvhJoint:
    """One BVH joint: parent index (-1 for the root), rest offset, channel names, end site."""

    name: str
    parent: int
    offset: np.ndarray
    channels: list[str] = field(default_factory=list)
    end_site: np.ndarray | None = None


@dataclass
class BvhData:
    """A parsed BVH file: joints in file order, frame time (s), channel values (F, C)."""

    joints: list[BvhJoint]
    frame_time: float
    values: np.ndarray

    def channel_columns(self) -> list[list[int]]:
        """Column indices of each joint's channels in `values`."""
        cols, start = [], 0
        for j in self.joints:
            cols.append(list(range(start, start + len(j.channels))))
            start += len(j.channels)
        return cols

    def rest_positions(self) -> np.ndarray:
        """Joint positions (J, 3) of the rest pose, root at the origin, file units/axes."""
        pos = np.zeros((len(self.joints), 3))
        for i, j in enumerate(self.joints):
            if j.parent >= 0:
                pos[i] = pos[j.parent] + j.offset
        return pos


class _Tokens:
    def __init__(self, text: str) -> None:
        self.items = text.replace("{", " { ").replace("}", " } ").split()
        self.i = 0

    def next(self, what: str) -> str:
        if self.i >= len(self.items):
            raise ValueError(f"BVH: file ends where {what} was expected")
        self.i += 1
        return self.items[self.i - 1]

    def expect(self, word: str) -> None:
        got = self.next(repr(word))
        if got.upper() != word.upper():
            raise ValueError(f"BVH: expected {word!r} but found {got!r}")

    def floats(self, n: int, what: str) -> np.ndarray:
        vals = [self.next(what) for _ in range(n)]
        try:
            return np.array([float(v) for v in vals])
        except ValueError:
            raise ValueError(f"BVH: {what} must be {n} numbers, got {vals}") from None


def parse_bvh(text: str) -> BvhData:
    """Parse BVH text. Raises ValueError naming what is malformed."""
    tok = _Tokens(text)
    tok.expect("HIERARCHY")
    joints: list[BvhJoint] = []
    stack: list[int] = []
    word = tok.next("ROOT")
    if word.upper() != "ROOT":
        raise ValueError(f"BVH: expected ROOT after HIERARCHY, found {word!r}")
    while True:
        if word.upper() in ("ROOT", "JOINT"):
            parts = []
            while (w := tok.next("joint name")) != "{":
                parts.append(w)
            if not parts:
                raise ValueError("BVH: a joint has no name")
            tok.expect("OFFSET")
            off = tok.floats(3, "OFFSET")
            tok.expect("CHANNELS")
            n_raw = tok.next("channel count")
            if not n_raw.isdigit():
                raise ValueError(
                    f"BVH: channel count {n_raw!r} of joint {' '.join(parts)} is not a number"
                )
            chans = [tok.next("channel name") for _ in range(int(n_raw))]
            for c in chans:
                if c.lower() not in {f"{a}{k}" for a in "xyz" for k in ("position", "rotation")}:
                    raise ValueError(f"BVH: unknown channel {c!r} in joint {' '.join(parts)}")
            joints.append(BvhJoint(" ".join(parts), stack[-1] if stack else -1, off, chans))
            stack.append(len(joints) - 1)
        elif word.upper() == "END":
            tok.expect("SITE")
            tok.expect("{")
            tok.expect("OFFSET")
            if not stack:
                raise ValueError("BVH: End Site outside any joint")
            joints[stack[-1]].end_site = tok.floats(3, "End Site OFFSET")
            tok.expect("}")
        elif word == "}":
            if not stack:
                raise ValueError("BVH: unbalanced '}' in HIERARCHY")
            stack.pop()
            if not stack:
                break
        else:
            raise ValueError(f"BVH: unexpected {word!r} in HIERARCHY")
        word = tok.next("'}' closing the hierarchy")
    tok.expect("MOTION")
    tok.expect("Frames:")
    n_raw = tok.next("frame count")
    if not n_raw.isdigit() or int(n_raw) < 1:
        raise ValueError(f"BVH: frame count {n_raw!r} must be a positive integer")
    tok.expect("Frame")
    tok.expect("Time:")
    frame_time = float(tok.floats(1, "Frame Time")[0])
    if not frame_time > 0:
        raise ValueError(f"BVH: Frame Time {frame_time} must be > 0")
    n_frames, n_ch = int(n_raw), sum(len(j.channels) for j in joints)
    rest = tok.items[tok.i :]
    if len(rest) != n_frames * n_ch:
        raise ValueError(
            f"BVH: MOTION has {len(rest)} values; {n_frames} frames × {n_ch} "
            f"channels need {n_frames * n_ch}"
        )
    try:
        values = np.array(rest, dtype=float).reshape(n_frames, n_ch)
    except ValueError:
        raise ValueError("BVH: MOTION holds a value that is not a number") from None
    if not np.isfinite(values).all():
        raise ValueError("BVH: MOTION holds NaN or infinite values")
    return BvhData(joints, frame_time, values)


def _elementary(axis: int, deg: np.ndarray) -> np.ndarray:
    aa = np.zeros((*deg.shape, 3))
    aa[..., axis] = np.radians(deg)
    return rot.axis_angle_to_quat(aa)


def bvh_global_rotations(data: BvhData) -> tuple[np.ndarray, np.ndarray]:
    """Global rotations (F, J, 4) of every BVH joint relative to the rest pose, and the global
    positions (F, J, 3), in file units and axes."""
    F, J = data.values.shape[0], len(data.joints)
    glob = np.zeros((F, J, 4))
    pos = np.zeros((F, J, 3))
    for i, (j, cols) in enumerate(zip(data.joints, data.channel_columns(), strict=True)):
        q = rot.identity_quat((F,))
        trans = np.zeros((F, 3))
        has_pos = False
        for c, col in zip(j.channels, cols, strict=True):
            axis = _AXES[c[0].upper()]
            if c.lower().endswith("rotation"):
                q = rot.quat_mul(q, _elementary(axis, data.values[:, col]))
            else:
                trans[:, axis] = data.values[:, col]
                has_pos = True
        if j.parent < 0:
            glob[:, i] = q
            pos[:, i] = trans if has_pos else j.offset
        else:
            p = j.parent
            glob[:, i] = rot.quat_mul(glob[:, p], q)
            pos[:, i] = pos[:, p] + rot.quat_apply(glob[:, p], np.broadcast_to(j.offset, (F, 3)))
    return glob, pos


def joint_map(data: BvhData, user: dict[int, list[str]] | None = None) -> dict[int, int]:
    """SMPL joint index → BVH joint index, by name or the user's mapping (names.py)."""
    return bvh_names.joint_map([j.name for j in data.joints], [j.parent for j in data.joints],
                               user)


def _round_axis(v: np.ndarray, what: str) -> np.ndarray:
    n = np.linalg.norm(v)
    if n < 1e-9:
        raise ValueError(f"BVH: cannot tell the {what} axis from the rest skeleton")
    a = int(np.argmax(np.abs(v)))
    out = np.zeros(3)
    out[a] = math.copysign(1.0, v[a])
    return out


def world_alignment(data: BvhData, mapping: dict[int, int]) -> np.ndarray:
    """Rotation matrix from the BVH world to ours, from the rest skeleton: up = feet → head,
    left = right hip → left hip, both rounded to the nearest coordinate axis."""
    rest = data.rest_positions()
    need = [JOINT_INDEX[n] for n in ("left_hip", "right_hip")]
    if not all(k in mapping for k in need):
        need = [JOINT_INDEX[n] for n in ("left_shoulder", "right_shoulder")]
    if not all(k in mapping for k in need):
        raise ValueError(
            "BVH: no left/right hip or shoulder joints found by name; cannot orient the skeleton"
        )
    left = _round_axis(rest[mapping[need[0]]] - rest[mapping[need[1]]], "left")
    top = next(
        (mapping[k] for k in (JOINT_INDEX["head"], JOINT_INDEX["neck"], SPINE[2]) if k in mapping),
        None,
    )
    if top is None:
        raise ValueError("BVH: no head, neck or spine joint found by name; cannot tell up")
    up_vec = rest[top] - rest[mapping[0]]
    up_vec = up_vec - (up_vec @ left) * left
    up = _round_axis(up_vec, "up")
    if abs(up @ left) > 0.5:
        raise ValueError("BVH: the rest skeleton's up and left axes coincide")
    return np.stack([np.cross(left, up), left, up])


def skeleton_height(data: BvhData, mapping: dict[int, int], up: np.ndarray) -> float | None:
    """Standing height of the BVH rest skeleton in file units (head joint above the lower
    ankle, completed with the skeleton module's proportions), or None without those joints."""
    rest = data.rest_positions() @ up
    keys = [JOINT_INDEX[n] for n in ("head", "left_ankle", "right_ankle")]
    if not all(k in mapping for k in keys):
        return None
    span = rest[mapping[keys[0]]] - min(rest[mapping[keys[1]]], rest[mapping[keys[2]]])
    return float(span / (1.0 - ANKLE_HEIGHT_FRAC - HEAD_TOP_FRAC)) if span > 0 else None


def _unit_factor(height_units: float | None, data: BvhData) -> float:
    """Metres per file unit: the unit in which the skeleton has a human height."""
    size = height_units
    if size is None:
        rest = data.rest_positions()
        size = float(np.ptp(rest, axis=0).max()) * 1.1
    for name in ("m", "cm", "mm", "inch"):
        if 1.0 <= size * UNITS_M[name] <= 2.5:
            return UNITS_M[name]
    raise ValueError(
        f"BVH: a skeleton {size:.3g} units tall is not a human in m, cm, mm or inches; pass units="
    )


def read_bvh(
    path: str | Path,
    height_m: float | None = None,
    mass_kg: float = 70.0,
    fps: float = 60.0,
    *,
    units: str | float = "auto",
    mapping: str | Path | None = None,
) -> Motion:
    """Read a BVH file as a Motion on the SMPL tree (see the module docstring).

    height_m: the subject's height (default: the BVH skeleton's own); units: "auto", one of
    UNITS_M or metres per file unit; mapping: a YAML file naming BVH joints per SMPL joint."""
    path = Path(path)
    if not path.is_file():
        raise ValueError(f"BVH: {path}: no such file")
    data = parse_bvh(path.read_text(errors="replace"))
    user = bvh_names.load_mapping(mapping) if mapping is not None else None
    return bvh_to_motion(data, height_m=height_m, mass_kg=mass_kg, fps=fps, units=units,
                         user_map=user)


def bvh_to_motion(
    data: BvhData,
    height_m: float | None = None,
    mass_kg: float = 70.0,
    fps: float = 60.0,
    units: str | float = "auto",
    user_map: dict[int, list[str]] | None = None,
) -> Motion:
    """Retarget parsed BVH data onto the SMPL tree (see read_bvh)."""
    mapping = joint_map(data, user_map)
    glob_b, pos_b = bvh_global_rotations(data)
    try:
        W = world_alignment(data, mapping)
        standing = bvh_rest.standing_rest(data.rest_positions() @ W.T, mapping)
    except ValueError:
        standing = False
    if standing:
        h_units = skeleton_height(data, mapping, W[2])
    else:
        W = bvh_rest.motion_world_alignment(pos_b, mapping)
        h_units = bvh_rest.leg_height(data.rest_positions(), mapping)
    if isinstance(units, str):
        if units == "auto":
            factor = _unit_factor(h_units, data)
        elif units in UNITS_M:
            factor = UNITS_M[units]
        else:
            raise ValueError(f"units={units!r}: use 'auto', one of {sorted(UNITS_M)} or a number")
    else:
        factor = float(units)
    src_height = h_units * factor if h_units is not None else None
    if height_m is None:
        if src_height is None:
            raise ValueError("BVH: no head/ankle joints to measure the subject; pass height_m")
        height_m = src_height
    skel = Skeleton(height_m)
    ratio = height_m / src_height if src_height else 1.0
    qW = rot.matrix_to_quat(W)
    rest_b = data.rest_positions() @ W.T
    F = glob_b.shape[0]
    glob_w = rot.quat_mul(rot.quat_mul(qW, glob_b), rot.quat_conj(qW))
    align = None
    if not standing:
        ends = [None if not kids else rest_b[kids[0]] - rest_b[i] for i, kids in
                enumerate([[k for k, c in enumerate(data.joints) if c.parent == i]
                           for i in range(len(data.joints))])]
        ends = [e if e is not None or j.end_site is None else W @ j.end_site
                for e, j in zip(ends, data.joints, strict=True)]
        align = bvh_rest.motion_rest_alignment(glob_w, pos_b @ W.T, mapping, skel, ends)
    glob = np.zeros((F, NUM_JOINTS, 4))
    for j in range(NUM_JOINTS):
        b = mapping.get(j)
        if b is None:
            glob[:, j] = glob[:, PARENTS[j]] if j > 0 else rot.identity_quat((F,))
            continue
        a = align[j] if align is not None else _rest_alignment(j, b, mapping, data, rest_b, W,
                                                               skel)
        glob[:, j] = rot.quat_mul(glob_w[:, b], a)
    root = pos_b[:, mapping[0]] @ W.T * factor * ratio
    src_fps = 1.0 / data.frame_time
    root, local = resample(root, local_from_global(glob), src_fps, fps)
    return Motion(
        fps=float(fps),
        root_pos=root,
        local_quat=rot.quat_normalize(local),
        height_m=float(height_m),
        mass_kg=float(mass_kg),
        labels=["bvh"],
    )


def _rest_alignment(
    j: int,
    b: int,
    mapping: dict[int, int],
    data: BvhData,
    rest_b: np.ndarray,
    W: np.ndarray,
    skel: Skeleton,
) -> np.ndarray:
    """Rotation taking SMPL bone j's rest direction onto its BVH bone's (limbs only).

    rest_b: the BVH rest joint positions in our axes. The BVH bone runs to the joint mapped to
    SMPL's child, else to the BVH joint's first child, else along its End Site."""
    child = ALIGNED.get(j)
    if child is None:
        return rot.identity_quat()
    kids = [i for i, jt in enumerate(data.joints) if jt.parent == b]
    site = data.joints[b].end_site
    if child in mapping:
        d_bvh = rest_b[mapping[child]] - rest_b[b]
    elif kids:
        d_bvh = rest_b[kids[0]] - rest_b[b]
    elif site is not None:
        d_bvh = W @ site
    else:
        return rot.identity_quat()
    if np.linalg.norm(d_bvh) < 1e-9:
        return rot.identity_quat()
    return rot.quat_between(skel.offsets[child], d_bvh)
