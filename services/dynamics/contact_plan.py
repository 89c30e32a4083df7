"""The contact-consistent reference the whole-body controller tracks (wbc.py).

KinematicsNet's estimate lets stance feet slide a few mm per frame and has no global position
of its own (its root path is the integrated, odometry-fused velocity, `Reference.est_root_pos`).
A `ContactPlan` turns it into targets that a rigid body on a floor can follow:

* **Stance phases** per foot from the insoles (contact, cleaned of gaps and blips as the gait
  events are, `analysis.events.clean_contact`), or without insoles from the estimate's foot
  stillness (horizontal speed below STILL_FOOT_MPS).
* **Pinned stance feet.** During a stance run the ankle target is fixed: horizontally at the
  median of the estimate's ankle over the run, vertically at the flat-foot ankle height, its
  heading the run's median foot yaw, sole flat. The plan never asks a stance foot to slide.
* **Swing feet** follow the estimate's ankle plus an offset that blends smoothly from the pin
  of the run it left to the pin of the run it lands in, so a swing goes from lift-off to the
  estimated landing, never below the floor.
* **The root path** is the estimate's root moved by the load-weighted offset of the stance
  feet (estimate → pin), low-passed: the pelvis is where the estimated pose puts it over the
  pinned feet, which also gives it a drift-free height.

Velocities and accelerations are central differences at the control rate.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from services.analysis.events import clean_contact
from services.body import rotations as rot
from services.body.skeleton import FOOT_JOINTS, KEY_JOINTS, Skeleton
from services.dynamics.reference import Reference
from services.motion.signals import smoothstep
from services.motion.soles import contact_runs
from services.signals import lowpass

STILL_FOOT_MPS = 0.3  # without insoles, a foot slower than this (horizontally) stands
SWING_CLEARANCE_M = 0.03
FLAT_BLEND = 0.35  # share of a swing at each end over which the foot turns flat
ROOT_CUTOFF_HZ = 3.0  # low-pass of the root correction (the load transfer between feet)
ROOT_Z_CUTOFF_HZ = 4.0  # low-pass of the pelvis height path (twice the step frequency)
FOOT_KEYS = (KEY_JOINTS.index(FOOT_JOINTS[0]), KEY_JOINTS.index(FOOT_JOINTS[1]))


@dataclass(frozen=True)
class ContactPlan:
    """Per-frame targets (T frames, world frame): root_pos, root_vel, root_acc (T, 3);
    root_quat (T, 4) and root_ang_vel (T, 3, world); hinge angles, rates, accelerations
    (T, 69); ankle targets foot_pos, foot_vel, foot_acc (T, 2, 3), foot_quat (T, 2, 4);
    stance (T, 2) bool; load (T, 2) the stance feet's share of the body weight (sums to 1
    where any foot stands); swing_phase (T, 2) 0 at lift-off to 1 at landing (0 in stance and
    in swings the recording does not bound)."""

    fps: float
    root_pos: np.ndarray
    root_vel: np.ndarray
    root_acc: np.ndarray
    root_quat: np.ndarray
    root_ang_vel: np.ndarray
    hinge_pos: np.ndarray
    hinge_vel: np.ndarray
    hinge_acc: np.ndarray
    foot_pos: np.ndarray
    foot_vel: np.ndarray
    foot_acc: np.ndarray
    foot_quat: np.ndarray
    stance: np.ndarray
    load: np.ndarray
    swing_phase: np.ndarray

    @property
    def num_frames(self) -> int:
        return int(self.root_pos.shape[0])


def stance_phases(ref: Reference) -> np.ndarray:
    """Stance (T, 2) bool per foot: the insoles' contact, or the estimate's still feet."""
    if ref.has_insoles:
        raw = ref.insole_contact
    else:
        feet = ref.key_vel[:, list(FOOT_KEYS), :2]
        raw = (np.linalg.norm(feet, axis=-1) < STILL_FOOT_MPS).astype(np.float64)
    return clean_contact(raw, ref.fps)


def _foot_offsets(est: np.ndarray, stance: np.ndarray, pin_z: float
                  ) -> tuple[np.ndarray, np.ndarray, np.ndarray, list[tuple[int, int]]]:
    """For one foot: the targets (T, 3), pinned during stance; the offset (T, 3) from the
    estimate's ankle `est` (T, 3) to the target, blended between runs; the swing phase (T,);
    and the stance runs."""
    T = est.shape[0]
    runs = contact_runs(stance)
    offset = np.zeros((T, 3))
    phase = np.zeros(T)
    if not runs:
        offset[:, 2] = np.maximum(0.0, pin_z - est[:, 2])
        return est + offset, offset, phase, runs
    pins = []
    for a, b in runs:
        pin = np.array([*np.median(est[a : b + 1, :2], axis=0), pin_z])
        offset[a : b + 1] = pin - est[a : b + 1]
        pins.append(pin)
    offset[: runs[0][0]] = offset[runs[0][0]]
    offset[runs[-1][1] + 1 :] = offset[runs[-1][1]]
    for (_, b), (a2, _) in zip(runs[:-1], runs[1:], strict=True):
        n = a2 - b
        phase[b + 1 : a2] = np.arange(1, n) / n
        s = smoothstep(phase[b + 1 : a2])[:, None]
        offset[b + 1 : a2] = (1.0 - s) * offset[b] + s * offset[a2]
    target = est + offset
    for (a, b), pin in zip(runs, pins, strict=True):
        target[a : b + 1] = pin
    target[:, 2] = np.maximum(target[:, 2], pin_z)  # no swing target below the floor
    # a swing clears the floor: at least SWING_CLEARANCE_M over the stance height at mid
    # swing (a half sine over the swing), so a low estimated swing does not scuff the toe box
    target[:, 2] = np.maximum(target[:, 2], pin_z + SWING_CLEARANCE_M * np.sin(np.pi * phase))
    for (_, b), (a2, _) in zip(runs[:-1], runs[1:], strict=True):
        # a soft landing: over the swing's last FLAT_BLEND the height descends to the floor
        # on a minimum-jerk curve, so the foot arrives with no vertical speed
        n = a2 - b
        k0 = b + 1 + int(np.floor((1.0 - FLAT_BLEND) * (n - 1)))
        if k0 >= a2:
            continue
        z0 = target[k0, 2]
        s = smoothstep(np.arange(1, a2 - k0 + 1) / (a2 - k0))
        target[k0 + 1 : a2 + 1, 2] = z0 + (pin_z - z0) * s[: a2 - k0]
    return target, target - est, phase, runs


def _flat_swing_ends(quat: np.ndarray, runs: list[tuple[int, int]]) -> None:
    """Swing orientations (T, 4) in place: from the estimate's, blended to the flat stance
    orientation over the first and last FLAT_BLEND of each swing, so a foot leaves and lands
    flat (a flat foot has a support area; a heel edge would rock)."""
    for (_, b), (a2, _) in zip(runs[:-1], runs[1:], strict=True):
        n = a2 - b
        if n < 2:
            continue
        phase = np.arange(1, n) / n
        lift = 1.0 - smoothstep(phase / FLAT_BLEND)
        land = smoothstep((phase - 1.0 + FLAT_BLEND) / FLAT_BLEND)
        mid = quat[b + 1 : a2]
        mid[:] = rot.quat_slerp(mid, np.broadcast_to(quat[b], mid.shape), lift)
        mid[:] = rot.quat_slerp(mid, np.broadcast_to(quat[a2], mid.shape), land)


def _load_share(ref: Reference, stance: np.ndarray) -> np.ndarray:
    st = stance.astype(np.float64)
    w = st * np.maximum(ref.insole_grf, 1.0) if ref.has_insoles else st
    total = w.sum(axis=1, keepdims=True)
    return np.where(total > 0, w / np.maximum(total, 1e-9), 0.0)


def build_plan(ref: Reference) -> ContactPlan:
    """The contact-consistent plan of a reference (see the module docstring)."""
    fps, dt = ref.fps, 1.0 / ref.fps
    skel = Skeleton(ref.height_m)
    stance = stance_phases(ref)
    est_root = ref.est_root_pos
    feet = np.zeros((ref.num_frames, 2, 3))
    offsets = np.zeros_like(feet)
    quat = np.empty((ref.num_frames, 2, 4))
    phase = np.zeros((ref.num_frames, 2))
    for side, j in enumerate(FOOT_JOINTS):
        ankle = est_root + ref.joint_rel[:, j]
        pin_z = float(skel.rest_positions[j, 2])  # flat-foot ankle height
        feet[:, side], offsets[:, side], phase[:, side], runs = _foot_offsets(
            ankle, stance[:, side], pin_z)
        quat[:, side] = ref.global_quat[:, j]
        yaw = np.unwrap(rot.heading_angle(ref.global_quat[:, j]))
        for a, b in runs:
            quat[a : b + 1, side] = rot.quat_about_z(np.float64(np.median(yaw[a : b + 1])))
        _flat_swing_ends(quat[:, side], runs)
    load = _load_share(ref, stance)
    correction = (load[..., None] * offsets).sum(axis=1)
    anyone = load.sum(axis=1) > 0.5
    if anyone.any():
        frames = np.arange(ref.num_frames)
        for k in range(3):
            correction[:, k] = np.interp(frames, frames[anyone], correction[anyone, k])
    else:  # no stance anywhere: the estimate's path, on its rest height
        correction[:] = 0.0
    # (even extension: the correction is an offset, level at the ends)
    root = est_root + lowpass(correction, fps, ROOT_CUTOFF_HZ, order=2, padtype="even")
    # the estimate's pelvis height is noisy (vertical accelerations of 8 m/s² and more, where
    # walking has about 3): its height path is low-passed at the step frequency's harmonics
    root[:, 2] = lowpass(root[:, 2], fps, ROOT_Z_CUTOFF_HZ, order=2, padtype="even")
    root_vel = np.gradient(root, dt, axis=0)
    foot_vel = np.gradient(feet, dt, axis=0)
    foot_vel[stance] = 0.0
    hinge = np.unwrap(ref.targets, axis=0)
    hinge_vel = np.gradient(hinge, dt, axis=0)
    root_quat = ref.global_quat[:, 0]
    return ContactPlan(
        fps=float(fps), root_pos=root, root_vel=root_vel,
        root_acc=np.gradient(root_vel, dt, axis=0), root_quat=root_quat,
        root_ang_vel=rot.angular_velocity(root_quat, fps), hinge_pos=hinge,
        hinge_vel=hinge_vel, hinge_acc=np.gradient(hinge_vel, dt, axis=0), foot_pos=feet,
        foot_vel=foot_vel, foot_acc=np.gradient(foot_vel, dt, axis=0), foot_quat=quat,
        stance=stance, load=load, swing_phase=phase)
