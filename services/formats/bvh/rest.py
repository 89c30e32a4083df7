"""BVH files whose rest pose is not a standing one (LAFAN1: every bone along its joint's +x, the
whole skeleton folded onto one line when all rotations are zero).

For those, the rest skeleton tells neither the world's up axis nor how each SMPL segment sits
in its BVH joint's frame. Both come from the motion instead:
* up: the mean direction from the pelvis to the head over the frames (the subject is upright
  on average), left: the first frame's hip line, both rounded to coordinate axes;
* each SMPL joint's rest alignment A (SMPL segment frame in its BVH joint's frame, constant):
  per frame, the segment's frame from the posed skeleton — its bone (to the next joint down the
  SMPL chain) and a second direction, the pelvis's left for the trunk, legs and feet, the
  body's forward for the arms — gives the SMPL global rotation G; A is the mean of G_bvh⁻¹·G
  over the frames. The bone direction is exact; the twist about it is the average of that
  second direction's, so joint positions are reproduced and the twist is near the truth
  where the segment's own twist stays small over the recording.
"""

from __future__ import annotations

import numpy as np

from services.body import rotations as rot
from services.body.skeleton import JOINT_INDEX, NUM_JOINTS, PARENTS, Skeleton

J = JOINT_INDEX
_LEFT, _FORWARD, _SHOULDERS = "left", "forward", "shoulders"
_TRUNK = tuple(J[n] for n in ("spine1", "spine2", "spine3", "neck", "head"))
# SMPL joint → (joints whose first mapped one ends its bone, second direction)
_SEGMENTS: dict[int, tuple[tuple[int, ...], str]] = {
    J["pelvis"]: (_TRUNK, _LEFT),
    J["spine1"]: (_TRUNK[1:], _LEFT),
    J["spine2"]: (_TRUNK[2:], _LEFT),
    J["spine3"]: (_TRUNK[3:], _SHOULDERS),
    J["neck"]: ((J["head"],), _SHOULDERS),
    **{J[f"{s}_{a}"]: ((J[f"{s}_{b}"],), _LEFT) for s in ("left", "right")
       for a, b in (("hip", "knee"), ("knee", "ankle"), ("ankle", "foot"))},
    **{J[f"{s}_{a}"]: ((J[f"{s}_{b}"],), _FORWARD) for s in ("left", "right")
       for a, b in (("collar", "shoulder"), ("shoulder", "elbow"), ("elbow", "wrist"),
                    ("wrist", "hand"))},
}


def _unit(v: np.ndarray) -> np.ndarray:
    return v / np.maximum(np.linalg.norm(v, axis=-1, keepdims=True), 1e-12)


def _frame(bone: np.ndarray, second: np.ndarray) -> np.ndarray:
    """Rotation matrices (…, 3, 3) with columns bone, second ⟂ bone, bone × second."""
    a = _unit(bone)
    b = _unit(second - (second * a).sum(-1, keepdims=True) * a)
    return np.stack([a, b, np.cross(a, b)], -1)


def standing_rest(rest: np.ndarray, mapping: dict[int, int]) -> bool:
    """Whether the rest skeleton (J, 3, our axes: z up) stands: its legs point down from the
    hips."""
    for s in ("left", "right"):
        hip, ankle = mapping.get(J[f"{s}_hip"]), mapping.get(J[f"{s}_ankle"])
        if hip is not None and ankle is not None:
            leg = rest[ankle] - rest[hip]
            if leg[2] > -0.5 * np.linalg.norm(leg):
                return False
    return True


def _round_axis(v: np.ndarray) -> np.ndarray:
    out = np.zeros(3)
    k = int(np.argmax(np.abs(v)))
    out[k] = np.sign(v[k])
    return out


def motion_world_alignment(pos: np.ndarray, mapping: dict[int, int]) -> np.ndarray:
    """Rotation matrix from the BVH world to ours from the posed skeleton (F, J, 3, file axes):
    up = mean pelvis → head (or neck), left = the first frame's hip line (the rest pose's says
    nothing about the world), both rounded to coordinate axes."""
    top = next((mapping[k] for k in (J["head"], J["neck"], J["spine3"]) if k in mapping), None)
    hips = [mapping.get(J["left_hip"]), mapping.get(J["right_hip"])]
    if top is None or None in hips:
        raise ValueError("BVH: no left/right hip joints and head or neck found by name; cannot "
                         "orient the skeleton (pass a joint mapping file)")
    up = _round_axis((pos[:, top] - pos[:, mapping[0]]).mean(0))
    left_vec = pos[0, hips[0]] - pos[0, hips[1]]
    left_vec = left_vec - (left_vec @ up) * up
    if np.linalg.norm(left_vec) < 1e-9:
        raise ValueError("BVH: cannot tell the left axis from the hips")
    left = _round_axis(left_vec)
    if abs(left @ up) > 0.5:
        raise ValueError("BVH: the skeleton's up and left axes coincide")
    return np.stack([np.cross(left, up), left, up])


def motion_rest_alignment(glob: np.ndarray, pos: np.ndarray, mapping: dict[int, int],
                          skel: Skeleton, ends: list[np.ndarray | None]) -> list[np.ndarray]:
    """Per SMPL joint, the rest alignment A (4,) with G_smpl = G_bvh · A (see the module
    docstring); glob (F, J, 4) and pos (F, J, 3) are the BVH joints' global rotations and
    positions in our axes; ends[b] the BVH joint's own bone (its first child's offset or its
    End Site, our axes) for segments whose SMPL child has no joint in the file. Joints without
    a bone take their parent's."""
    F = glob.shape[0]
    rest = skel.fk(rot.identity_quat((1, NUM_JOINTS)), np.zeros((1, 3)))[0][0]
    lh, rh = mapping[J["left_hip"]], mapping[J["right_hip"]]
    left_t = pos[:, lh] - pos[:, rh]
    top = next(mapping[k] for k in (J["neck"], J["head"], J["spine3"]) if k in mapping)
    up_t = pos[:, top] - pos[:, mapping[0]]
    lc, rc = mapping.get(J["left_collar"]), mapping.get(J["right_collar"])
    shoulders = pos[:, lc] - pos[:, rc] if lc is not None and rc is not None else left_t
    second_t = {_LEFT: left_t, _FORWARD: np.cross(left_t, up_t), _SHOULDERS: shoulders}
    # the same directions in the SMPL rest pose
    left_s = rest[J["left_hip"]] - rest[J["right_hip"]]
    up_s = rest[next(k for k in (J["neck"], J["head"], J["spine3"]) if k in mapping)] - rest[0]
    shoulders_s = rest[J["left_collar"]] - rest[J["right_collar"]] if lc is not None and \
        rc is not None else left_s
    second_s = {_LEFT: left_s, _FORWARD: np.cross(left_s, up_s), _SHOULDERS: shoulders_s}
    out: list[np.ndarray] = []
    for j in range(NUM_JOINTS):
        inherited = out[PARENTS[j]] if j > 0 else rot.identity_quat()
        seg = _SEGMENTS.get(j)
        if j not in mapping or seg is None:
            out.append(inherited)
            continue
        b = mapping[j]
        end = next((k for k in seg[0] if k in mapping and mapping[k] != b), None)
        if end is not None:
            bone_t = pos[:, mapping[end]] - pos[:, b]
            bone_s = rest[end] - rest[j]
        elif ends[b] is not None and np.linalg.norm(ends[b]) > 1e-9:
            bone_t = rot.quat_apply(glob[:, b], np.broadcast_to(ends[b], (F, 3)))
            bone_s = rest[seg[0][0]] - rest[j]
        else:
            out.append(inherited)
            continue
        g = rot.matrix_to_quat(_frame(bone_t, second_t[seg[1]])
                               @ _frame(bone_s, second_s[seg[1]]).T)
        a = rot.quat_mul(rot.quat_conj(glob[:, b]), g)
        a = a * np.where((a @ a[0]) < 0, -1.0, 1.0)[:, None]  # one hemisphere
        out.append(rot.quat_normalize(a.mean(0)) if F else inherited)
    return out


def leg_height(rest: np.ndarray, mapping: dict[int, int]) -> float | None:
    """Standing height in file units from the leg bones (hip → knee → ankle, a length the rest
    pose keeps whatever its angles), by the SMPL template's proportions."""
    ref = Skeleton(1.0).offsets
    for s in ("left", "right"):
        k = [mapping.get(J[f"{s}_{n}"]) for n in ("hip", "knee", "ankle")]
        if None not in k:
            leg = np.linalg.norm(rest[k[1]] - rest[k[0]]) + np.linalg.norm(rest[k[2]] - rest[k[1]])
            smpl = np.linalg.norm(ref[J[f"{s}_knee"]]) + np.linalg.norm(ref[J[f"{s}_ankle"]])
            return float(leg / smpl)
    return None
