"""The subject-scaled MuJoCo humanoid: MJCF builder and the qpos / qvel / actuator layout.

One MuJoCo body per SMPL joint, named as `skeleton.JOINT_NAMES`, nested as `skeleton.PARENTS`,
with its origin at the joint and its frame aligned with the rest pose (no body quat), so
`data.xpos` / `data.xquat` equal `Skeleton.fk` for the same local rotations. The pelvis has a
free joint; every other body has three hinges f"{joint}_x", f"{joint}_y", f"{joint}_z" about its
own x, y, z axes, in that order, so its local rotation is Rx(a)·Ry(b)·Rz(c)
(`rotations.euler_xyz_to_quat`).

Layout. MuJoCo numbers bodies and joints depth-first through the tree, which cannot be SMPL
order (SMPL lists both hips before the left knee), so:
* actuators are in SMPL order: actuator k drives hinge `HINGE_NAMES[k]` (joints 1..23 × x, y, z);
  ctrl is the PD target angle (rad), ctrlrange = the joint range;
* qpos = [root pos 3 (world), root quat 4 (w, x, y, z), 69 hinge angles in tree order];
  `QPOS_HINGE_ADR[k]` is the qpos index of hinge k (SMPL order), `QVEL_HINGE_ADR[k]` its qvel
  index; qvel = [root linear velocity 3 (world frame), root angular velocity 3 (pelvis frame),
  69 hinge rates];
* `BODY_ID[j]` is the MuJoCo body id of SMPL joint j, so `data.xpos[BODY_ID]` is in SMPL order.

Contacts: only the four foot boxes (and the hands, optionally) collide, and only with the floor.
PD gains, torque limits, joint damping and armature are scaled by the torque scale
(mass / 70 kg) · (height / 1.70 m): gravity and inertial torques grow with mass × length, so the
same gains give the same joint deflection under load for every subject.
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from functools import cached_property
from typing import Any

import mujoco
import numpy as np

from services.body import anthropometry as anthro
from services.body import rotations as rot
from services.body.skeleton import (
    FOOT_HALF_WIDTH,
    FOOT_JOINTS,
    JOINT_NAMES,
    NUM_JOINTS,
    TOE_JOINTS,
    Skeleton,
    children,
    sole_points,
)
from services.signals import GRAVITY

REFERENCE_MASS_KG = 70.0
REFERENCE_HEIGHT_M = 1.70
AXES = ("x", "y", "z")

# ---------------------------------------------------------------------------------------------
# Layout
# ---------------------------------------------------------------------------------------------

JOINT_ORDER: tuple[str, ...] = JOINT_NAMES[1:]
HINGE_NAMES: tuple[str, ...] = tuple(f"{j}_{a}" for j in JOINT_ORDER for a in AXES)
NUM_HINGES = len(HINGE_NAMES)  # 69
ROOT_JOINT = "root"
NQ = 7 + NUM_HINGES  # 76
NV = 6 + NUM_HINGES  # 75
NU = NUM_HINGES  # 69
QPOS_ROOT_POS = slice(0, 3)
QPOS_ROOT_QUAT = slice(3, 7)
QVEL_ROOT_LIN = slice(0, 3)
QVEL_ROOT_ANG = slice(3, 6)


def _tree_order() -> tuple[int, ...]:
    order: list[int] = []

    def visit(j: int) -> None:
        order.append(j)
        for c in children(j):
            visit(c)

    visit(0)
    return tuple(order)


BODY_ORDER: tuple[int, ...] = _tree_order()  # SMPL joint of MuJoCo bodies 1..24
BODY_ID = np.empty(NUM_JOINTS, dtype=np.int64)  # MuJoCo body id of each SMPL joint
BODY_ID[list(BODY_ORDER)] = np.arange(1, NUM_JOINTS + 1)
_HINGE_RANK = np.array([BODY_ORDER.index(j) - 1 for j in range(1, NUM_JOINTS)])
QPOS_HINGE_ADR = (7 + 3 * _HINGE_RANK[:, None] + np.arange(3)).reshape(-1)
QVEL_HINGE_ADR = QPOS_HINGE_ADR - 1

SOLE_SITES = ("left_sole", "right_sole")
HEEL_SITES = ("left_heel", "right_heel")
TOE_SITES = ("left_toe", "right_toe")
FOOT_GEOMS = ("left_rearfoot", "left_forefoot", "right_rearfoot", "right_forefoot")
FLOOR_GEOM = "floor"
FLOOR_FRICTION = (1.0, 0.005, 0.0001)
# MuJoCo's contacts are soft: with the default solref (0.02 s) a loaded foot box sinks into
# the floor (DynamicsNet rollouts, simulated frames: mean 2.4 mm, 90th percentile 6.7 mm;
# standing still 0.8 mm). The foot boxes' contacts are stiffer (their solref is mixed with
# the floor's, 0.015 s in effect) and start 1 mm above their surface: rollouts mean 1.1 mm,
# 90th percentile 3.2 mm; standing still the soles rest 0.5 mm above the floor.
FOOT_SOLREF = (0.01, 1.0)  # time constant s, damping ratio
FOOT_CONTACT_MARGIN = 0.001  # m

# ---------------------------------------------------------------------------------------------
# Joint limits, degrees, for the left side and the midline; the right side mirrors them.
# Rest pose: SMPL T-pose, facing +x, left at +y, legs along -z, arms along ±y, palms down.
# Signs (left side), checked by forward kinematics in the tests:
#   spine/neck/head  x: lean toward the left (-) / right (+) ... y: flexion (+) / extension (-)
#                    z: twist
#   hip              x: abduction (+) / adduction (-)   y: flexion (-, knee forward)
#                    z: rotation, internal (-) / external (+)
#   knee             y: flexion (+, shank back); x, z: small play
#   ankle            x: eversion (+) / inversion (-)   y: plantarflexion (+) / dorsiflexion (-)
#   foot (toes)      y: toe flexion (+) / extension (-)
#   collar           x: elevation (+) / depression (-)   z: protraction (-) / retraction (+)
#   shoulder         x: arm down (-90) / up (+)   y: axial twist
#                    z: arm forward (-) / back (+)  (horizontal at T-pose, sagittal arms down)
#   elbow            z: flexion (-, forearm forward)   y: pronation / supination
#   wrist            x: flexion (-, palm side) / extension (+)   z: ulnar / radial deviation
# Mirroring a rotation through the sagittal plane negates its x and z angles, keeps y.
# ---------------------------------------------------------------------------------------------

LIMITS_DEG: dict[str, tuple[tuple[float, float], tuple[float, float], tuple[float, float]]] = {
    #               x               y               z
    "left_hip":      ((-30.0, 50.0), (-125.0, 30.0), (-45.0, 50.0)),
    "spine1":        ((-30.0, 30.0), (-30.0, 60.0), (-30.0, 30.0)),
    "left_knee":     ((-8.0, 8.0), (-5.0, 150.0), (-20.0, 20.0)),
    "spine2":        ((-25.0, 25.0), (-25.0, 45.0), (-30.0, 30.0)),
    "left_ankle":    ((-35.0, 25.0), (-35.0, 55.0), (-30.0, 30.0)),
    "spine3":        ((-25.0, 25.0), (-25.0, 45.0), (-30.0, 30.0)),
    "left_foot":     ((-10.0, 10.0), (-60.0, 40.0), (-10.0, 10.0)),
    "neck":          ((-40.0, 40.0), (-50.0, 60.0), (-60.0, 60.0)),
    "left_collar":   ((-20.0, 35.0), (-20.0, 20.0), (-30.0, 30.0)),
    "head":          ((-30.0, 30.0), (-40.0, 45.0), (-50.0, 50.0)),
    "left_shoulder": ((-100.0, 90.0), (-90.0, 90.0), (-150.0, 60.0)),
    "left_elbow":    ((-20.0, 20.0), (-90.0, 90.0), (-150.0, 5.0)),
    "left_wrist":    ((-80.0, 70.0), (-45.0, 45.0), (-35.0, 35.0)),
    "left_hand":     ((-90.0, 30.0), (-20.0, 20.0), (-20.0, 20.0)),
}


def _limits_for(joint: str) -> tuple[tuple[float, float], ...]:
    if joint in LIMITS_DEG:
        return LIMITS_DEG[joint]
    if not joint.startswith("right_"):
        raise KeyError(f"no joint limits for {joint!r}")
    (xl, xh), y, (zl, zh) = LIMITS_DEG["left_" + joint[len("right_"):]]
    return ((-xh, -xl), y, (-zh, -zl))


JOINT_RANGE_DEG = np.array([_limits_for(j) for j in JOINT_ORDER]).reshape(NUM_HINGES, 2)
JOINT_RANGE = np.deg2rad(JOINT_RANGE_DEG)  # (69, 2) rad, SMPL hinge order

# ---------------------------------------------------------------------------------------------
# PD gains (PHC) and torque limits at the reference subject (70 kg, 1.70 m): kp N·m/rad,
# kd N·m·s/rad, limit N·m.
# ---------------------------------------------------------------------------------------------

_GAIN_GROUPS: tuple[tuple[tuple[str, ...], float, float, float], ...] = (
    (("hip", "knee", "ankle"), 800.0, 80.0, 500.0),
    (("foot",), 500.0, 50.0, 200.0),
    (("spine1", "spine2", "spine3"), 1000.0, 100.0, 500.0),
    (("neck",), 500.0, 50.0, 200.0),
    (("head",), 500.0, 50.0, 150.0),
    (("collar",), 500.0, 50.0, 200.0),
    (("shoulder",), 500.0, 50.0, 250.0),
    (("elbow",), 500.0, 50.0, 200.0),
    (("wrist", "hand"), 300.0, 30.0, 150.0),
)
JOINT_DAMPING = 1.0  # N·m·s/rad at the reference subject (passive, on top of the PD's kd)
JOINT_ARMATURE = 0.01  # kg·m² at the reference subject


def _gains(joint: str) -> tuple[float, float, float]:
    part = joint.removeprefix("left_").removeprefix("right_")
    for names, kp, kd, limit in _GAIN_GROUPS:
        if part in names:
            return kp, kd, limit
    raise KeyError(f"no PD gains for {joint!r}")


_REF_GAINS = np.repeat(np.array([_gains(j) for j in JOINT_ORDER]), 3, axis=0)
KP_REF, KD_REF, TORQUE_LIMIT_REF = _REF_GAINS.T  # (69,) each, SMPL hinge order

# ---------------------------------------------------------------------------------------------
# Geometry (m at the 1.70 m template, scaled with height): capsule radius of each body.
# ---------------------------------------------------------------------------------------------

RADIUS = np.array([
    0.090,  # pelvis
    0.070, 0.070,  # thighs
    0.085,  # spine1
    0.050, 0.050,  # shanks
    0.090,  # spine2
    0.040, 0.040,  # rear feet
    0.085,  # spine3
    0.020, 0.020,  # toes
    0.045,  # neck
    0.045, 0.045,  # collars
    0.095,  # head
    0.045, 0.045,  # upper arms
    0.038, 0.038,  # forearms
    0.030, 0.030,  # palms
    0.018, 0.018,  # fingers
])
REARFOOT_HEIGHT = 0.050  # rear-foot box height above the sole
FOREFOOT_HEIGHT = 0.025  # forefoot box height above the sole

_HAND_JOINTS = (20, 21, 22, 23)  # wrists (palms) and hands (fingers)

# ---------------------------------------------------------------------------------------------
# Spec and builder
# ---------------------------------------------------------------------------------------------


def _fmt(*values: float) -> str:
    return " ".join(format(float(v), ".10g") for v in values)


@dataclass(frozen=True)
class HumanoidSpec:
    """Everything that defines one subject's humanoid; `mjcf()` writes it."""

    height_m: float
    mass_kg: float
    timestep: float = 1.0 / 480.0
    floor: bool = True
    hand_contacts: bool = False
    # "position": PD actuators (ctrl = target angle, rad); "motor": torque (ctrl = N·m, wbc.py)
    actuation: str = "position"
    # the toe box on the ankle body (heel to toe tip): a loaded toe hinge folds (wbc.py)
    rigid_sole: bool = False

    def __post_init__(self) -> None:
        if self.actuation not in ("position", "motor"):
            raise ValueError(f"actuation={self.actuation!r} must be 'position' or 'motor'")
        for name, value, lo, hi, unit in (
            ("height_m", self.height_m, 0.5, 2.5, "m"),
            ("mass_kg", self.mass_kg, 10.0, 300.0, "kg"),
            ("timestep", self.timestep, 1e-4, 0.02, "s"),
        ):
            try:
                finite = math.isfinite(float(value))
            except (TypeError, ValueError):
                finite = False
            if not finite:
                raise ValueError(f"{name} must be a finite number, got {value!r}")
            if not lo <= value <= hi:
                raise ValueError(f"{name} must be within [{lo}, {hi}] {unit}, got {value}")

    @cached_property
    def skeleton(self) -> Skeleton:
        return Skeleton(self.height_m)

    @property
    def torque_scale(self) -> float:
        """Factor on kp, kd, torque limits, damping: (mass / 70 kg) · (height / 1.70 m)."""
        return (self.mass_kg / REFERENCE_MASS_KG) * (self.height_m / REFERENCE_HEIGHT_M)

    @property
    def kp(self) -> np.ndarray:
        """Position gains (69,) N·m/rad, SMPL hinge order."""
        return KP_REF * self.torque_scale

    @property
    def kd(self) -> np.ndarray:
        """Velocity gains (69,) N·m·s/rad."""
        return KD_REF * self.torque_scale

    @property
    def torque_limit(self) -> np.ndarray:
        """Actuator torque limits (69,) N·m."""
        return TORQUE_LIMIT_REF * self.torque_scale

    @property
    def armature(self) -> float:
        """Joint armature, kg·m², scaled as inertia: mass · height²."""
        return JOINT_ARMATURE * (self.mass_kg / REFERENCE_MASS_KG) * (
            self.height_m / REFERENCE_HEIGHT_M) ** 2

    def rest_qpos(self) -> np.ndarray:
        """qpos (76,) of the rest pose standing on the floor."""
        return rest_qpos(self.height_m)

    def mjcf(self) -> str:
        """The MJCF XML document."""
        skel = self.skeleton
        model_name = f"grip_humanoid_{self.height_m:.3f}m_{self.mass_kg:.1f}kg"
        root = ET.Element("mujoco", model=model_name)
        ET.SubElement(root, "compiler", angle="radian", inertiafromgeom="false",
                      autolimits="true")
        ET.SubElement(root, "option", timestep=_fmt(self.timestep), gravity=f"0 0 {-GRAVITY}",
                      integrator="implicitfast")
        ET.SubElement(root, "statistic", center=_fmt(0, 0, 0.5 * self.height_m),
                      extent=_fmt(self.height_m))
        world = ET.SubElement(root, "worldbody")
        ET.SubElement(world, "light", name="sun", directional="true", pos="0 0 5",
                      dir="0 0 -1")
        if self.floor:
            ET.SubElement(world, "geom", name=FLOOR_GEOM, type="plane", size="0 0 0.05",
                          friction=_fmt(*FLOOR_FRICTION), contype="1", conaffinity="0",
                          condim="3", rgba="0.8 0.8 0.8 1")
        self._body(world, 0, skel)
        act = ET.SubElement(root, "actuator")
        kp, kd, lim = self.kp, self.kd, self.torque_limit
        for k, name in enumerate(HINGE_NAMES):
            if self.actuation == "motor":
                ET.SubElement(act, "motor", name=name, joint=name, ctrllimited="true",
                              ctrlrange=_fmt(-lim[k], lim[k]))
                continue
            ET.SubElement(act, "position", name=name, joint=name, kp=_fmt(kp[k]),
                          kv=_fmt(kd[k]), ctrllimited="true", ctrlrange=_fmt(*JOINT_RANGE[k]),
                          forcelimited="true", forcerange=_fmt(-lim[k], lim[k]))
        ET.indent(root)
        return ET.tostring(root, encoding="unicode") + "\n"

    # -- bodies ------------------------------------------------------------------------------

    def _body(self, parent: ET.Element, j: int, skel: Skeleton) -> None:
        name = JOINT_NAMES[j]
        pos = (0.0, 0.0, skel.rest_root_height) if j == 0 else skel.offsets[j]
        body = ET.SubElement(parent, "body", name=name, pos=_fmt(*pos))
        if j == 0:
            ET.SubElement(body, "freejoint", name=ROOT_JOINT)
        else:
            damping = _fmt(JOINT_DAMPING * self.torque_scale)
            k0 = 3 * (j - 1)
            for a, axis in enumerate(("1 0 0", "0 1 0", "0 0 1")):
                ET.SubElement(body, "joint", name=HINGE_NAMES[k0 + a], type="hinge", axis=axis,
                              range=_fmt(*JOINT_RANGE[k0 + a]), limited="true",
                              damping=damping, armature=_fmt(self.armature))
        self._inertial(body, j, skel)
        self._geoms(body, j, skel)
        for c in children(j):
            self._body(body, c, skel)

    def _inertial(self, body: ET.Element, j: int, skel: Skeleton) -> None:
        """Mass from the anthropometric tables; inertia of a solid cylinder along the segment."""
        m = float(anthro.segment_masses(self.mass_kg)[j])
        seg = anthro.distal_offsets(skel)[j]
        length = float(np.linalg.norm(seg))
        r = RADIUS[j] * skel.scale
        axial = 0.5 * m * r * r
        transverse = m * (3.0 * r * r + length * length) / 12.0
        ET.SubElement(body, "inertial", pos=_fmt(*anthro.com_local(skel)[j]), mass=_fmt(m),
                      quat=_fmt(*rot.quat_between(np.array([0.0, 0.0, 1.0]), seg)),
                      diaginertia=_fmt(transverse, transverse, axial))

    def _geoms(self, body: ET.Element, j: int, skel: Skeleton) -> None:
        s = skel.scale
        name = JOINT_NAMES[j]
        collide = self.hand_contacts and j in _HAND_JOINTS
        contact = {"contype": "0", "conaffinity": "1" if collide else "0"}
        if j in FOOT_JOINTS:
            self._rearfoot(body, j, skel)
            if self.rigid_sole:
                side = FOOT_JOINTS.index(j)
                self._forefoot(body, TOE_JOINTS[side], skel, skel.offsets[TOE_JOINTS[side]])
            return
        if j in TOE_JOINTS:
            if not self.rigid_sole:
                self._forefoot(body, j, skel)
            return
        if j == 15:  # head: a sphere whose top is the head top
            r = RADIUS[j] * s
            ET.SubElement(body, "geom", name=name, type="sphere", size=_fmt(r),
                          pos=_fmt(0.01 * s, 0.0, skel.height_m * 0.070 - r), **contact)
            return
        ends = [skel.offsets[c] for c in children(j)] or [anthro.distal_offsets(skel)[j]]
        kids = children(j) or [j]
        for k, (end, c) in enumerate(zip(ends, kids, strict=True)):
            r = min(RADIUS[j], RADIUS[c]) * s
            geom_name = name if len(ends) == 1 else f"{name}_{k}"
            ET.SubElement(body, "geom", name=geom_name, type="capsule", size=_fmt(r),
                          fromto=_fmt(0.0, 0.0, 0.0, *end), **contact)

    def _rearfoot(self, body: ET.Element, j: int, skel: Skeleton) -> None:
        """Heel-to-ball box on the ankle body (`skeleton.sole_points`), bottom on the floor."""
        s = skel.scale
        side = FOOT_JOINTS.index(j)
        tag = ("left", "right")[side]
        pts = sole_points(skel, side)
        sole_z = float(pts["heel"][2])  # the floor in this body's rest frame
        heel, ball = pts["heel"][:2], pts["ball"][:2]
        d = ball - heel
        half = np.array([0.5 * np.linalg.norm(d), FOOT_HALF_WIDTH * s, 0.5 * REARFOOT_HEIGHT * s])
        mid = 0.5 * (heel + ball)
        yaw = math.atan2(d[1], d[0])
        ET.SubElement(body, "geom", name=f"{tag}_rearfoot", type="box", size=_fmt(*half),
                      pos=_fmt(mid[0], mid[1], sole_z + half[2]),
                      quat=_fmt(*rot.quat_about_z(np.float64(yaw))), contype="0",
                      conaffinity="1", condim="3", friction=_fmt(*FLOOR_FRICTION),
                      margin=_fmt(FOOT_CONTACT_MARGIN), solref=_fmt(*FOOT_SOLREF))
        ET.SubElement(body, "site", name=f"{tag}_sole", pos=_fmt(0.0, 0.0, sole_z),
                      size=_fmt(0.01 * s))
        ET.SubElement(body, "site", name=f"{tag}_heel", pos=_fmt(*pts["heel"]),
                      size=_fmt(0.01 * s))

    def _forefoot(self, body: ET.Element, j: int, skel: Skeleton,
                  at: np.ndarray | None = None) -> None:
        """Toe box, toe joint to tip, on the toe body (or the ankle body, toe joint at `at`)."""
        s = skel.scale
        side = TOE_JOINTS.index(j)
        tag = ("left", "right")[side]
        base = np.zeros(3) if at is None else at
        tip = sole_points(skel, side)["toe"] + base
        half = np.array([0.5 * (tip[0] - base[0]), FOOT_HALF_WIDTH * s, 0.5 * FOREFOOT_HEIGHT * s])
        ET.SubElement(body, "geom", name=f"{tag}_forefoot", type="box", size=_fmt(*half),
                      pos=_fmt(base[0] + half[0], tip[1], tip[2] + half[2]), contype="0",
                      conaffinity="1", condim="3", friction=_fmt(*FLOOR_FRICTION),
                      margin=_fmt(FOOT_CONTACT_MARGIN), solref=_fmt(*FOOT_SOLREF))
        ET.SubElement(body, "site", name=f"{tag}_toe", pos=_fmt(*tip), size=_fmt(0.01 * s))


def build_mjcf(height_m: float, mass_kg: float, *, timestep: float = 1.0 / 480.0,
               floor: bool = True, hand_contacts: bool = False) -> str:
    """MJCF XML of the humanoid for a subject of `height_m` and `mass_kg`."""
    return HumanoidSpec(height_m, mass_kg, timestep=timestep, floor=floor,
                        hand_contacts=hand_contacts).mjcf()


def load_model(height_m: float, mass_kg: float, **kw: Any) -> mujoco.MjModel:
    """The compiled MuJoCo model (keywords as `build_mjcf`)."""
    return mujoco.MjModel.from_xml_string(build_mjcf(height_m, mass_kg, **kw))


# ---------------------------------------------------------------------------------------------
# Pose ↔ qpos
# ---------------------------------------------------------------------------------------------


def _wrap(a: np.ndarray) -> np.ndarray:
    return (a + np.pi) % (2.0 * np.pi) - np.pi


def euler_within_limits(local_quat: np.ndarray) -> np.ndarray:
    """Hinge angles (…, 69) for local rotations (…, 23, 4) of joints 1..23.

    Of the two XYZ decompositions of each rotation, (a, b, c) and (a+π, π−b, c+π), the one
    that violates the joint limits least is returned (e.g. hip flexion beyond 90°).
    """
    local_quat = np.asarray(local_quat, dtype=np.float64)
    if local_quat.shape[-2:] != (NUM_JOINTS - 1, 4):
        raise ValueError(f"local_quat has shape {local_quat.shape}; expected (..., 23, 4)")
    e1 = rot.quat_to_euler_xyz(local_quat)
    e2 = _wrap(np.stack([e1[..., 0] + np.pi, np.pi - e1[..., 1], e1[..., 2] + np.pi], -1))
    lo = JOINT_RANGE[:, 0].reshape(NUM_JOINTS - 1, 3)
    hi = JOINT_RANGE[:, 1].reshape(NUM_JOINTS - 1, 3)

    def violation(e: np.ndarray) -> np.ndarray:
        return (np.maximum(lo - e, 0.0) + np.maximum(e - hi, 0.0)).sum(-1)

    use2 = violation(e2) < violation(e1) - 1e-12
    e = np.where(use2[..., None], e2, e1)
    return e.reshape(*e.shape[:-2], NUM_HINGES)


def pose_to_qpos(local_quat: np.ndarray, root_pos: np.ndarray) -> np.ndarray:
    """qpos (…, 76) from SMPL local rotations (…, 24, 4) and root positions (…, 3)."""
    local_quat = np.asarray(local_quat, dtype=np.float64)
    root_pos = np.asarray(root_pos, dtype=np.float64)
    if local_quat.shape[-2:] != (NUM_JOINTS, 4):
        raise ValueError(f"local_quat has shape {local_quat.shape}; expected (..., 24, 4)")
    if root_pos.shape != local_quat.shape[:-2] + (3,):
        raise ValueError(f"root_pos has shape {root_pos.shape}; expected "
                         f"{local_quat.shape[:-2] + (3,)}")
    qpos = np.zeros(local_quat.shape[:-2] + (NQ,))
    qpos[..., QPOS_ROOT_POS] = root_pos
    qpos[..., QPOS_ROOT_QUAT] = rot.quat_normalize(local_quat[..., 0, :])
    qpos[..., QPOS_HINGE_ADR] = euler_within_limits(local_quat[..., 1:, :])
    return qpos


def qpos_to_pose(qpos: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """SMPL local rotations (…, 24, 4) and root positions (…, 3) from qpos (…, 76)."""
    qpos = np.asarray(qpos, dtype=np.float64)
    if qpos.shape[-1] != NQ:
        raise ValueError(f"qpos has {qpos.shape[-1]} entries in its last axis; expected {NQ}")
    hinges = qpos[..., QPOS_HINGE_ADR].reshape(*qpos.shape[:-1], NUM_JOINTS - 1, 3)
    local = np.concatenate([rot.quat_normalize(qpos[..., None, QPOS_ROOT_QUAT]),
                            rot.euler_xyz_to_quat(hinges)], axis=-2)
    return local, qpos[..., QPOS_ROOT_POS].copy()


def rest_qpos(height_m: float) -> np.ndarray:
    """qpos (76,) of the rest pose with the root at `Skeleton(height_m).rest_root_height`."""
    qpos = np.zeros(NQ)
    qpos[2] = Skeleton(height_m).rest_root_height
    qpos[3] = 1.0
    return qpos
