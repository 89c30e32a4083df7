"""The contact plan's root height: measured where the foot rolls, within the stance legs' reach."""

from __future__ import annotations

import numpy as np
import pytest

from services.body import rotations as rot
from services.body.skeleton import FOOT_JOINTS, Skeleton, sole_points
from services.dynamics import contact_plan as cp
from services.dynamics.reference import Reference
from services.motion.procedural import generate_motion


def _foot_rolled(skel: Skeleton, side: int, pitch_deg: float, about: str, lift: float = 0.0
                 ) -> tuple[np.ndarray, np.ndarray]:
    """An ankle position (1, 3) and rotation (1, 4) of a foot facing +x, turned by pitch_deg
    about the y axis (toes down for +) through its sole point `about`, then lifted."""
    sp = sole_points(skel, side)
    ankle_rest = np.array([0.0, 0.0, skel.rest_positions[FOOT_JOINTS[side], 2]])
    pivot = ankle_rest + sp[about]
    q = rot.axis_angle_to_quat(np.array([0.0, np.radians(pitch_deg), 0.0]))
    ankle = pivot + rot.quat_apply(q, ankle_rest - pivot) + np.array([0.0, 0.0, lift])
    return ankle[None], q[None]


def test_a_foot_stands_at_the_height_of_the_point_it_rolls_about():
    skel = Skeleton(1.75)
    flat = cp.sole_drop(skel, 0, *_foot_rolled(skel, 0, 0.0, "heel"))
    assert flat == pytest.approx([0.0], abs=1e-9)
    lifted = cp.sole_drop(skel, 0, *_foot_rolled(skel, 0, 0.0, "heel", lift=0.01))
    assert lifted == pytest.approx([0.01], abs=1e-9)
    # heel raised 30° about the ball: the ankle rises by centimetres, the foot does not
    ankle, q = _foot_rolled(skel, 1, 30.0, "ball")
    assert ankle[0, 2] - skel.rest_positions[FOOT_JOINTS[1], 2] > 0.03
    assert cp.sole_drop(skel, 1, ankle, q) == pytest.approx([0.0], abs=1e-3)
    # toes up 20° on the heel
    assert cp.sole_drop(skel, 1, *_foot_rolled(skel, 1, -20.0, "heel")) == pytest.approx(
        [0.0], abs=1e-3)


def _excess_reach(plan: cp.ContactPlan, ref: Reference) -> float:
    """The most (m) any stance leg's hip-to-pinned-ankle distance exceeds its reach with the
    knee bent REACH_KNEE_DEG."""
    skel = Skeleton(ref.height_m)
    cos = np.cos(np.radians(cp.REACH_KNEE_DEG))
    worst = -np.inf
    for side, (hip, knee, ankle) in enumerate(cp.LEGS):
        a, b = np.linalg.norm(skel.offsets[knee]), np.linalg.norm(skel.offsets[ankle])
        reach = np.sqrt(a * a + b * b + 2.0 * a * b * cos)
        dist = np.linalg.norm(plan.root_pos + ref.joint_rel[:, hip] - plan.foot_pos[:, side],
                              axis=1)
        worst = max(worst, float((dist - reach)[plan.stance[:, side]].max()))
    return worst


def test_the_pelvis_is_lowered_where_a_stance_leg_cannot_reach_its_pinned_foot(monkeypatch):
    ref = Reference.from_motion(generate_motion(11, 4.0), name="walk")
    assert _excess_reach(cp.build_plan(ref), ref) <= 0.002
    # the same walk with the height path left as the estimate has it overreaches
    monkeypatch.setattr(cp, "reach_limit", lambda root, *a: root[:, 2])
    assert _excess_reach(cp.build_plan(ref), ref) > 0.01
