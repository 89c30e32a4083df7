"""SMPL parameter files (AMASS, PRISM-style .npz) → Motion, and Motion → SMPL parameters.

A file holds `poses` (T, 72) SMPL axis-angle (T, 156 SMPL-H / 165 SMPL-X: the first 66 are
the body, the hands get the identity), or `root_orient` (T, 3) + `pose_body` (T, 63); `trans`
(T, 3); and its rate in `mocap_framerate`, `mocap_frame_rate`, `fps` or `frame_rate`.

SMPL's body axes are x left, y up, z forward; ours are x forward, y left, z up: v_ours =
C · v_smpl with C the proper permutation (x, y, z)_SMPL → (z, x, y)_ours, and every joint
rotation maps as C R Cᵀ. The world the root rotation and `trans` live in is either SMPL's own
y-up frame (up="y": PRISM-style, the root rotation is the body's orientation in SMPL axes) or
AMASS's z-up world (up="z": the root rotation already contains the y-up → z-up flip, so our
root is R_root Cᵀ and positions are used as they are). `trans` is the translation of the whole
body, not the pelvis: the pelvis joint sits at trans + J₀, J₀ the pelvis of the rest body
(SMPL_PELVIS_REST for betas = 0; betas are ignored). Positions are scaled by the height ratio.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from services.body import rotations as rot
from services.body.skeleton import NUM_JOINTS, TEMPLATE_HEIGHT_M
from services.motion.clip import Motion
from services.motion.resample import resample

# (x, y, z)_SMPL → (z, x, y)_ours: v_ours = C @ v_smpl.
C = np.array([[0.0, 0.0, 1.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])
# Pelvis joint of the SMPL rest body (betas = 0), SMPL axes, m.
SMPL_PELVIS_REST = np.array([-0.00217, -0.22333, 0.02859])
FRAMERATE_KEYS = ("mocap_framerate", "mocap_frame_rate", "fps", "frame_rate")
_BODY = 22  # joints carried by SMPL-H / SMPL-X body poses


def _q(m: np.ndarray) -> np.ndarray:
    return rot.matrix_to_quat(m)


def smpl_to_ours(quat: np.ndarray) -> np.ndarray:
    """Rotations in SMPL axes → the same rotations in ours (C R Cᵀ), quaternions (…, 4)."""
    qc = _q(C)
    return rot.quat_mul(rot.quat_mul(qc, quat), rot.quat_conj(qc))


def ours_to_smpl(quat: np.ndarray) -> np.ndarray:
    """Inverse of smpl_to_ours."""
    qc = _q(C)
    return rot.quat_mul(rot.quat_mul(rot.quat_conj(qc), quat), qc)


def _framerate(data: dict[str, np.ndarray]) -> float:
    for k in FRAMERATE_KEYS:
        if k in data:
            v = float(np.asarray(data[k]).reshape(-1)[0])
            if not v > 0:
                raise ValueError(f"{k}={v} must be > 0")
            return v
    raise ValueError(f"no frame rate: expected one of {FRAMERATE_KEYS}")


def _body_pose(data: dict[str, np.ndarray]) -> np.ndarray:
    """Axis-angle (T, 24, 3) of the 24 SMPL joints from `poses` or root_orient + pose_body."""
    if "poses" in data:
        p = np.asarray(data["poses"], dtype=float)
        if p.ndim != 2 or p.shape[1] not in (66, 72, 156, 165):
            raise ValueError(
                f"poses has shape {p.shape}; expected (T, 72), (T, 156), (T, 165) or (T, 66)"
            )
    elif "root_orient" in data and "pose_body" in data:
        ro, pb = np.asarray(data["root_orient"], float), np.asarray(data["pose_body"], float)
        if ro.ndim != 2 or ro.shape[1] != 3 or pb.shape != (ro.shape[0], 63):
            raise ValueError(
                f"root_orient {ro.shape} / pose_body {pb.shape}: expected (T, 3) and (T, 63)"
            )
        p = np.concatenate([ro, pb], axis=1)
    else:
        raise ValueError("no pose: expected `poses` or `root_orient` + `pose_body`")
    T = p.shape[0]
    out = np.zeros((T, NUM_JOINTS, 3))
    n = NUM_JOINTS if p.shape[1] == 72 else _BODY
    out[:, :n] = p[:, : 3 * n].reshape(T, n, 3)
    if not np.isfinite(out).all():
        raise ValueError("poses hold NaN or infinite values")
    return out


def smpl_params_to_motion(
    poses: np.ndarray,
    trans: np.ndarray,
    src_fps: float,
    height_m: float | None = None,
    mass_kg: float = 70.0,
    fps: float = 60.0,
    up: str = "y",
    pelvis_rest: np.ndarray = SMPL_PELVIS_REST,
    source_height_m: float = TEMPLATE_HEIGHT_M,
) -> Motion:
    """Axis-angle poses (T, 24, 3) and trans (T, 3) in SMPL convention → Motion (see module)."""
    if up not in ("y", "z"):
        raise ValueError(f"up={up!r} must be 'y' (SMPL world) or 'z' (AMASS world)")
    T = poses.shape[0]
    trans = np.asarray(trans, dtype=float)
    if trans.shape != (T, 3):
        raise ValueError(f"trans has shape {trans.shape}; expected ({T}, 3)")
    if T < 1:
        raise ValueError("the file has no frames")
    height = source_height_m if height_m is None else float(height_m)
    q = rot.axis_angle_to_quat(poses)
    local = smpl_to_ours(q)
    pelvis = trans + pelvis_rest
    if up == "z":
        local[:, 0] = rot.quat_mul(q[:, 0], rot.quat_conj(_q(C)))
        root = pelvis
    else:
        root = pelvis @ C.T
    root = root * (height / source_height_m)
    root, local = resample(root, local, src_fps, fps)
    return Motion(
        fps=float(fps),
        root_pos=root,
        local_quat=rot.quat_normalize(local),
        height_m=height,
        mass_kg=float(mass_kg),
        labels=["smpl"],
    )


def read_smpl_npz(
    path: str | Path,
    height_m: float | None = None,
    mass_kg: float = 70.0,
    fps: float = 60.0,
    *,
    up: str = "y",
    pelvis_rest: np.ndarray = SMPL_PELVIS_REST,
) -> Motion:
    """Read an AMASS / PRISM-style SMPL .npz as a Motion (see the module docstring).

    up="y": the file's world is SMPL's y-up frame; up="z": AMASS's z-up world. height_m: the
    subject's height (default: the SMPL template's); positions scale by the height ratio."""
    with np.load(Path(path), allow_pickle=False) as f:
        data = {k: f[k] for k in f.files}
    if "trans" not in data:
        raise ValueError(f"{path}: no `trans` array")
    return smpl_params_to_motion(
        _body_pose(data),
        data["trans"],
        _framerate(data),
        height_m=height_m,
        mass_kg=mass_kg,
        fps=fps,
        up=up,
        pelvis_rest=pelvis_rest,
    )


def motion_to_smpl_params(
    motion: Motion,
    up: str = "y",
    pelvis_rest: np.ndarray = SMPL_PELVIS_REST,
    source_height_m: float = TEMPLATE_HEIGHT_M,
) -> dict[str, np.ndarray]:
    """A Motion as SMPL parameters: poses (T, 72), trans (T, 3), mocap_framerate — the inverse
    of smpl_params_to_motion (AMASS convention for up="z")."""
    if up not in ("y", "z"):
        raise ValueError(f"up={up!r} must be 'y' or 'z'")
    q = ours_to_smpl(motion.local_quat)
    if up == "z":
        q[:, 0] = rot.quat_mul(motion.local_quat[:, 0], _q(C))
    root = motion.root_pos * (source_height_m / motion.height_m)
    pelvis = root if up == "z" else root @ C
    return {
        "poses": rot.quat_to_axis_angle(q).reshape(motion.num_frames, 72),
        "trans": pelvis - pelvis_rest,
        "mocap_framerate": np.array(motion.fps),
    }
