"""What DynamicsNet tracks: one sequence's kinematic estimate, sensors and (in training) truth.

A `Reference` holds, at the control rate (60 Hz), the KinematicsNet estimate (root-relative joint
positions, global and local rotations, key-joint velocities; all world axes, no global position),
the raw sensor features the policy sees (`kinematics.features.sensor_features`, 57 per frame),
the insole arrays (None for a reference without insoles: `has_insoles`), and optionally the
`Truth` (root trajectory, local rotations, global joint positions, contact). Everything the
environment needs per step is precomputed once as arrays
(hinge targets, estimate angular velocities, truth velocities, init states), so a step only
indexes them.

Helpers: `target_angles` (PD targets from the estimate), `qpos_from_pose` / `qvel_from_sequence`
(reference-state init), `perfect_estimate` (an estimate equal to the truth, for oracle training
and tests).
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property
from typing import TYPE_CHECKING

import numpy as np

from services.body import humanoid as hum
from services.body import rotations as rot
from services.body.skeleton import (
    KEY_JOINTS,
    LEAF_JOINTS,
    NUM_JOINTS,
    SENSOR_SEGMENTS,
    Skeleton,
)
from services.kinematics.features import NUM_INPUTS, KinematicEstimate, sensor_features
from services.sensors.odometry import positions

if TYPE_CHECKING:
    from services.motion.clip import Motion
    from services.sensors.format import Session

SENSOR_SEG = list(SENSOR_SEGMENTS)
KEY = list(KEY_JOINTS)
ROOT_KEY = KEY_JOINTS.index(0)  # the root's row in key_vel
HINGE_LO = hum.JOINT_RANGE[:, 0]
HINGE_HI = hum.JOINT_RANGE[:, 1]


def _array(name: str, value: np.ndarray, shape: tuple[int, ...]) -> np.ndarray:
    a = np.asarray(value, dtype=np.float64)
    if a.shape != shape:
        raise ValueError(f"{name} has shape {a.shape}; expected {shape}")
    if not np.isfinite(a).all():
        raise ValueError(f"{name} contains NaN or infinite values")
    return a


def _frozen(a: np.ndarray) -> np.ndarray:
    a.setflags(write=False)
    return a


# ---------------------------------------------------------------------------------------------
# Pose → MuJoCo state
# ---------------------------------------------------------------------------------------------


def hinge_angles(local_quat: np.ndarray) -> np.ndarray:
    """Hinge angles (…, 69), SMPL hinge order, of local rotations (…, 24, 4), clipped to range."""
    local_quat = np.asarray(local_quat, dtype=np.float64)
    if local_quat.shape[-2:] != (NUM_JOINTS, 4):
        raise ValueError(f"local_quat has shape {local_quat.shape}; expected (..., 24, 4)")
    return np.clip(hum.euler_within_limits(local_quat[..., 1:, :]), HINGE_LO, HINGE_HI)


def qpos_from_pose(root_pos: np.ndarray, local_quat: np.ndarray) -> np.ndarray:
    """qpos (…, 76) of a pose: root position, root rotation, hinge angles clipped to range."""
    qpos = hum.pose_to_qpos(local_quat, root_pos)
    qpos[..., hum.QPOS_HINGE_ADR] = np.clip(qpos[..., hum.QPOS_HINGE_ADR], HINGE_LO, HINGE_HI)
    return qpos


def qvel_from_sequence(root_pos: np.ndarray, local_quat: np.ndarray, fps: float) -> np.ndarray:
    """qvel (T, 75) of a pose sequence by central differences (one-sided at the ends).

    Root linear velocity in the world frame, root angular velocity in the pelvis frame (MuJoCo's
    free-joint convention), hinge rates from the (clipped, unwrapped) hinge angles.
    """
    root_pos = np.asarray(root_pos, dtype=np.float64)
    local_quat = np.asarray(local_quat, dtype=np.float64)
    T = root_pos.shape[0]
    if T < 2 or root_pos.shape != (T, 3) or local_quat.shape != (T, NUM_JOINTS, 4):
        raise ValueError(f"root_pos {root_pos.shape} and local_quat {local_quat.shape} must be "
                         "(T, 3) and (T, 24, 4) with T >= 2")
    if not fps > 0:
        raise ValueError(f"fps={fps} must be positive")
    qvel = np.zeros((T, hum.NV))
    qvel[:, hum.QVEL_ROOT_LIN] = np.gradient(root_pos, 1.0 / fps, axis=0)
    root_q = rot.quat_normalize(local_quat[:, 0])
    omega = rot.angular_velocity(root_q, fps)
    qvel[:, hum.QVEL_ROOT_ANG] = rot.quat_apply(rot.quat_conj(root_q), omega)
    angles = np.unwrap(hinge_angles(local_quat), axis=0)
    qvel[:, hum.QVEL_HINGE_ADR] = np.gradient(angles, 1.0 / fps, axis=0)
    return qvel


def perfect_estimate(root_pos: np.ndarray, local_quat: np.ndarray, height_m: float,
                     fps: float) -> KinematicEstimate:
    """A KinematicEstimate equal to the truth of a pose sequence (T, 3), (T, 24, 4)."""
    pos, gq = Skeleton(height_m).fk(np.asarray(local_quat, dtype=np.float64),
                                    np.asarray(root_pos, dtype=np.float64))
    rel = pos - pos[:, :1]
    vel = np.gradient(pos[:, KEY], 1.0 / fps, axis=0)
    return KinematicEstimate(leaf_rel=rel[:, list(LEAF_JOINTS)], joint_rel=rel, global_quat=gq,
                             local_quat=np.asarray(local_quat, dtype=np.float64).copy(),
                             key_vel=vel, fps=float(fps))


# ---------------------------------------------------------------------------------------------
# Per-frame views
# ---------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class EstFrame:
    """The estimate at one frame, world axes: what `state_difference` compares against.

    joint_rel (24, 3) root-relative joint positions; sensor_quat (4, 4) global rotations of the
    sensor segments; sensor_ang_vel (4, 3) their angular velocities (rad/s); key_vel (6, 3)
    velocities of the key joints (skeleton.KEY_JOINTS); sensor_mat (4, 3, 3) the rotations as
    matrices (derived from sensor_quat when not given).
    """

    joint_rel: np.ndarray
    sensor_quat: np.ndarray
    sensor_ang_vel: np.ndarray
    key_vel: np.ndarray
    sensor_mat: np.ndarray | None = None

    def __post_init__(self) -> None:
        for name, shape in (("joint_rel", (NUM_JOINTS, 3)), ("sensor_quat", (len(SENSOR_SEG), 4)),
                            ("sensor_ang_vel", (len(SENSOR_SEG), 3)),
                            ("key_vel", (len(KEY_JOINTS), 3))):
            if np.shape(getattr(self, name)) != shape:
                raise ValueError(f"EstFrame.{name} has shape {np.shape(getattr(self, name))}; "
                                 f"expected {shape}")
        if self.sensor_mat is None:
            object.__setattr__(self, "sensor_mat", rot.quat_to_matrix(
                rot.quat_normalize(np.asarray(self.sensor_quat, dtype=np.float64))))


@dataclass(frozen=True)
class TruthFrame:
    """The truth at one frame, world frame, SMPL order: body_pos (24, 3), body_quat (24, 4),
    body_lin_vel (24, 3), body_ang_vel (24, 3), contact (2,), body_mat (24, 3, 3) (derived
    from body_quat when not given)."""

    body_pos: np.ndarray
    body_quat: np.ndarray
    body_lin_vel: np.ndarray
    body_ang_vel: np.ndarray
    contact: np.ndarray
    body_mat: np.ndarray | None = None

    def __post_init__(self) -> None:
        if self.body_mat is None:
            object.__setattr__(self, "body_mat", rot.quat_to_matrix(
                rot.quat_normalize(np.asarray(self.body_quat, dtype=np.float64))))


@dataclass(eq=False)
class Truth:
    """Ground truth of a sequence: root_pos (T, 3), local_quat (T, 24, 4), joint_pos (T, 24, 3)
    global, contact (T, 2) 0/1."""

    root_pos: np.ndarray
    local_quat: np.ndarray
    joint_pos: np.ndarray
    contact: np.ndarray

    def __post_init__(self) -> None:
        T = np.shape(self.root_pos)[0] if np.ndim(self.root_pos) else 0
        self.root_pos = _array("truth root_pos", self.root_pos, (T, 3))
        self.local_quat = _array("truth local_quat", self.local_quat, (T, NUM_JOINTS, 4))
        self.joint_pos = _array("truth joint_pos", self.joint_pos, (T, NUM_JOINTS, 3))
        self.contact = _array("truth contact", self.contact, (T, 2))

    @property
    def num_frames(self) -> int:
        return int(self.root_pos.shape[0])


# ---------------------------------------------------------------------------------------------
# The reference
# ---------------------------------------------------------------------------------------------


@dataclass(eq=False)
class Reference:
    """One sequence for DynamicsNet (see the module docstring); all arrays have T frames."""

    fps: float
    height_m: float
    mass_kg: float
    joint_rel: np.ndarray  # (T, 24, 3) estimate, root-relative, world axes
    global_quat: np.ndarray  # (T, 24, 4)
    local_quat: np.ndarray  # (T, 24, 4)
    key_vel: np.ndarray  # (T, 6, 3)
    sensors: np.ndarray  # (T, 57) float32
    # the insoles' signals; None for a reference without insoles (their ablation)
    insole_grf: np.ndarray | None  # (T, 2) N
    insole_cop: np.ndarray | None  # (T, 2, 2) m
    insole_contact: np.ndarray | None  # (T, 2)
    truth: Truth | None = None
    name: str = ""
    # where `est_root_pos` starts (3,); None: the rest pelvis height over the origin. A window
    # of a longer reference starts where the whole one's path is at its first frame.
    root_start: np.ndarray | None = None

    def __post_init__(self) -> None:
        if not (np.isfinite(self.fps) and self.fps > 0):
            raise ValueError(f"fps={self.fps} must be positive")
        Skeleton(self.height_m)  # validates the height
        if not (np.isfinite(self.mass_kg) and 10.0 <= self.mass_kg <= 300.0):
            raise ValueError(f"mass_kg={self.mass_kg} is not a plausible body mass")
        T = np.shape(self.joint_rel)[0] if np.ndim(self.joint_rel) else 0
        if T < 2:
            raise ValueError(f"a reference needs at least 2 frames, got {T}")
        self.joint_rel = _array("joint_rel", self.joint_rel, (T, NUM_JOINTS, 3))
        self.global_quat = rot.quat_normalize(
            _array("global_quat", self.global_quat, (T, NUM_JOINTS, 4)))
        self.local_quat = rot.quat_normalize(
            _array("local_quat", self.local_quat, (T, NUM_JOINTS, 4)))
        self.key_vel = _array("key_vel", self.key_vel, (T, len(KEY_JOINTS), 3))
        self.sensors = _array("sensors", self.sensors, (T, NUM_INPUTS)).astype(np.float32)
        insoles = [self.insole_grf, self.insole_cop, self.insole_contact]
        if any(a is None for a in insoles) and not all(a is None for a in insoles):
            raise ValueError("insole_grf, insole_cop and insole_contact are given together or "
                             "not at all")
        if self.has_insoles:
            self.insole_grf = _array("insole_grf", self.insole_grf, (T, 2))
            self.insole_cop = _array("insole_cop", self.insole_cop, (T, 2, 2))
            self.insole_contact = _array("insole_contact", self.insole_contact, (T, 2))
        if self.truth is not None and self.truth.num_frames != T:
            raise ValueError(f"truth has {self.truth.num_frames} frames, the estimate {T}")
        if self.root_start is not None:
            self.root_start = _array("root_start", self.root_start, (3,))

    @property
    def has_insoles(self) -> bool:
        return self.insole_contact is not None

    # -- constructors ------------------------------------------------------------------------

    @classmethod
    def from_estimate(cls, estimate: KinematicEstimate, session: Session, *,
                      with_truth: bool = True, mask_insoles: bool = False,
                      name: str = "", frames: slice | None = None,
                      root_start: np.ndarray | None = None) -> Reference:
        """From KinematicsNet's estimate of a 60 Hz session; truth from its truth_* arrays.
        `mask_insoles`: a reference without insoles (zeroed in the policy's sensor inputs, and
        no insole signals for the balance feedforward or the recovery). `frames` (a slice
        with step 1): the estimate is of those frames of the session only, and so is the
        reference, its path starting at `root_start` (see the field)."""
        if abs(float(estimate.fps) - float(session.fps)) > 1e-6 * session.fps:
            raise ValueError(f"estimate at {estimate.fps} Hz, session at {session.fps} Hz")
        k = frames if frames is not None else slice(None)
        n = len(range(*k.indices(session.num_frames)))
        if k.step not in (None, 1) or n != estimate.joint_rel.shape[0]:
            raise ValueError(f"frames={k} must be a slice with step 1 over the estimate's "
                             f"{estimate.joint_rel.shape[0]} frames (it spans {n})")
        subj = session.meta.subject
        truth = session_truth(session, k) if with_truth else None
        x = sensor_features(session.imu_ori[k], session.imu_acc[k], session.insole_grf[k],
                            session.insole_cop[k], session.insole_contact[k], subj.mass_kg,
                            subj.height_m, mask_insoles)
        return cls(fps=float(estimate.fps), height_m=subj.height_m, mass_kg=subj.mass_kg,
                   joint_rel=estimate.joint_rel, global_quat=estimate.global_quat,
                   local_quat=estimate.local_quat, key_vel=estimate.key_vel, sensors=x,
                   insole_grf=None if mask_insoles else session.insole_grf[k],
                   insole_cop=None if mask_insoles else session.insole_cop[k],
                   insole_contact=None if mask_insoles else session.insole_contact[k],
                   truth=truth, name=name, root_start=root_start)

    @classmethod
    def from_motion(cls, motion: Motion, *, name: str = "") -> Reference:
        """An oracle reference: the estimate equals the motion, sensors are noise-free."""
        from services.sensors.synth import clean_signals

        arrays, truth = clean_signals(motion)
        est = perfect_estimate(motion.root_pos, motion.local_quat, motion.height_m, motion.fps)
        x = sensor_features(arrays["imu_ori"], arrays["imu_acc"], arrays["insole_grf"],
                            arrays["insole_cop"], arrays["insole_contact"], motion.mass_kg,
                            motion.height_m)
        return cls(fps=float(motion.fps), height_m=motion.height_m, mass_kg=motion.mass_kg,
                   joint_rel=est.joint_rel, global_quat=est.global_quat,
                   local_quat=est.local_quat, key_vel=est.key_vel, sensors=x,
                   insole_grf=arrays["insole_grf"], insole_cop=arrays["insole_cop"],
                   insole_contact=arrays["insole_contact"],
                   truth=Truth(truth["root_pos"], truth["joint_quat"], truth["joint_pos"],
                               truth["contact"]),
                   name=name or ",".join(motion.labels))

    # -- sizes -------------------------------------------------------------------------------

    @property
    def num_frames(self) -> int:
        return int(self.joint_rel.shape[0])

    @property
    def has_truth(self) -> bool:
        return self.truth is not None

    # -- estimate-derived arrays -------------------------------------------------------------

    @cached_property
    def targets(self) -> np.ndarray:
        """Hinge PD targets (T, 69) from the estimate's local rotations, clipped to range."""
        return _frozen(hinge_angles(self.local_quat))

    @cached_property
    def target_rates(self) -> np.ndarray:
        """Hinge target rates (T, 69) rad/s by causal differences of `targets` over two frames,
        (θ_t − θ_{t−2}) · fps / 2 (one frame at t = 1, zero at t = 0): frame t needs only the
        estimate up to t."""
        th = np.unwrap(self.targets, axis=0)
        rate = np.zeros_like(th)
        rate[1] = (th[1] - th[0]) * self.fps
        rate[2:] = (th[2:] - th[:-2]) * (0.5 * self.fps)
        return _frozen(rate)

    @cached_property
    def est_ang_vel(self) -> np.ndarray:
        """Angular velocities (T, 24, 3) of the estimate's global rotations, rad/s."""
        return _frozen(rot.angular_velocity(self.global_quat, self.fps))

    @cached_property
    def _sensor_quat(self) -> np.ndarray:
        return np.ascontiguousarray(self.global_quat[:, SENSOR_SEG])

    @cached_property
    def _sensor_mat(self) -> np.ndarray:
        return _frozen(rot.quat_to_matrix(self._sensor_quat))

    @cached_property
    def _sensor_ang_vel(self) -> np.ndarray:
        return np.ascontiguousarray(self.est_ang_vel[:, SENSOR_SEG])

    def est_frame(self, t: int) -> EstFrame:
        """The estimate at frame t (views into precomputed arrays)."""
        return EstFrame(self.joint_rel[t], self._sensor_quat[t], self._sensor_ang_vel[t],
                        self.key_vel[t], self._sensor_mat[t])

    @cached_property
    def est_root_pos(self) -> np.ndarray:
        """Root trajectory (T, 3) integrated from the estimated root velocity, starting at the
        rest pelvis height over the origin (the estimate has no global position)."""
        start = self.root_start
        if start is None:
            start = np.array([0.0, 0.0, Skeleton(self.height_m).rest_root_height])
        return start + positions(self.key_vel[:, ROOT_KEY], self.fps)

    @cached_property
    def est_qpos(self) -> np.ndarray:
        """Init states (T, 76) from the estimate (root from `est_root_pos`)."""
        return qpos_from_pose(self.est_root_pos, self.local_quat)

    @cached_property
    def est_qvel(self) -> np.ndarray:
        """Init velocities (T, 75) from the estimate."""
        qvel = qvel_from_sequence(self.est_root_pos, self.local_quat, self.fps)
        qvel[:, hum.QVEL_ROOT_LIN] = self.key_vel[:, ROOT_KEY]
        return qvel

    # -- truth-derived arrays ----------------------------------------------------------------

    def _need_truth(self) -> Truth:
        if self.truth is None:
            raise ValueError(f"reference {self.name!r} has no truth (training needs truth_* "
                             "arrays)")
        return self.truth

    @cached_property
    def truth_global_quat(self) -> np.ndarray:
        """Global truth rotations (T, 24, 4)."""
        tr = self._need_truth()
        return Skeleton(self.height_m).fk(tr.local_quat, tr.root_pos)[1]

    @cached_property
    def truth_global_mat(self) -> np.ndarray:
        """Global truth rotations as matrices (T, 24, 3, 3)."""
        return _frozen(rot.quat_to_matrix(self.truth_global_quat))

    @cached_property
    def truth_lin_vel(self) -> np.ndarray:
        """Truth joint velocities (T, 24, 3), m/s."""
        return np.gradient(self._need_truth().joint_pos, 1.0 / self.fps, axis=0)

    @cached_property
    def truth_ang_vel(self) -> np.ndarray:
        """Truth body angular velocities (T, 24, 3), rad/s, world frame."""
        return rot.angular_velocity(self.truth_global_quat, self.fps)

    @cached_property
    def truth_qpos(self) -> np.ndarray:
        """Init states (T, 76) from the truth."""
        tr = self._need_truth()
        return qpos_from_pose(tr.root_pos, tr.local_quat)

    @cached_property
    def truth_qvel(self) -> np.ndarray:
        """Init velocities (T, 75) from the truth."""
        tr = self._need_truth()
        return qvel_from_sequence(tr.root_pos, tr.local_quat, self.fps)

    def truth_frame(self, t: int) -> TruthFrame:
        """The truth at frame t."""
        tr = self._need_truth()
        return TruthFrame(tr.joint_pos[t], self.truth_global_quat[t], self.truth_lin_vel[t],
                          self.truth_ang_vel[t], tr.contact[t], self.truth_global_mat[t])

    def init_state(self, t: int) -> tuple[np.ndarray, np.ndarray, bool]:
        """(qpos, qvel, from_truth) for reference-state init at frame t: the truth when
        available, else the estimate."""
        if not 0 <= t < self.num_frames:
            raise ValueError(f"frame {t} is outside the reference's {self.num_frames} frames")
        if self.truth is not None:
            return self.truth_qpos[t].copy(), self.truth_qvel[t].copy(), True
        return self.est_qpos[t].copy(), self.est_qvel[t].copy(), False

    def amp_frames(self) -> np.ndarray:
        """AMP features (T, amp.FRAME_DIM) of the truth motion: the discriminator's real data."""
        from services.dynamics.amp import frame_features

        tr = self._need_truth()
        qpos, qvel = self.truth_qpos, self.truth_qvel
        root_q = qpos[:, hum.QPOS_ROOT_QUAT]
        return frame_features(tr.root_pos, root_q, qvel[:, hum.QVEL_ROOT_LIN],
                              rot.quat_apply(root_q, qvel[:, hum.QVEL_ROOT_ANG]),
                              qpos[:, hum.QPOS_HINGE_ADR], qvel[:, hum.QVEL_HINGE_ADR],
                              tr.joint_pos)


def target_angles(ref: Reference, t: int) -> np.ndarray:
    """Hinge PD targets (69,) at frame t: the estimate's local rotations as in-limit hinge
    angles (`humanoid.euler_within_limits`), clipped to the joint ranges."""
    if not 0 <= t < ref.num_frames:
        raise ValueError(f"frame {t} is outside the reference's {ref.num_frames} frames")
    return ref.targets[t]


def session_truth(session: Session, frames: slice | None = None) -> Truth | None:
    """The Truth carried by a session's truth_* arrays (of `frames`: all when None), or None
    when it has none."""
    keys = ("truth_root_pos", "truth_joint_quat", "truth_joint_pos", "truth_contact")
    if not all(k in session.truth for k in keys):
        return None
    k = frames if frames is not None else slice(None)
    return Truth(*(session.truth[key][k] for key in keys))


STANDING_SHOULDER_DEG = 75.0  # arms hanging 15° out from the sides


def standing_reference(height_m: float = 1.75, mass_kg: float = 70.0, seconds: float = 2.0,
                       fps: float = 60.0) -> Reference:
    """An oracle reference of quiet standing, arms down, soles on the floor (smoke tests,
    benchmarks, a first curriculum stage)."""
    from services.motion.clip import Motion

    T = int(round(seconds * fps)) + 1
    if T < 3:
        raise ValueError(f"seconds={seconds} at fps={fps} gives fewer than 3 frames")
    angles = np.zeros((T, hum.NUM_HINGES))
    shoulder = np.deg2rad(STANDING_SHOULDER_DEG)
    angles[:, hum.HINGE_NAMES.index("left_shoulder_x")] = -shoulder
    angles[:, hum.HINGE_NAMES.index("right_shoulder_x")] = shoulder
    local = rot.identity_quat((T, NUM_JOINTS))
    local[:, 1:] = rot.euler_xyz_to_quat(angles.reshape(T, NUM_JOINTS - 1, 3))
    skel = Skeleton(height_m)
    root = np.tile([0.0, 0.0, skel.rest_root_height], (T, 1))
    return Reference.from_motion(Motion(fps, root, local, height_m, mass_kg), name="standing")
