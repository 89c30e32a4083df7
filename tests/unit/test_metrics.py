"""Foot metrics of services.analysis.metrics on procedural motion, whose feet neither slide
nor penetrate by construction."""

from __future__ import annotations

import numpy as np
import pytest

from services.analysis import metrics as m
from services.body.skeleton import FOOT_JOINTS
from services.motion.procedural import generate_motion
from services.motion.soles import sole_world


@pytest.fixture(scope="module")
def walk():
    return generate_motion(3, 10.0)


def _feet(motion, root_pos):
    pos, glob = motion.skeleton.fk(motion.local_quat, root_pos)
    return sole_world(motion.skeleton, pos, glob), pos[:, list(FOOT_JOINTS)]


def test_the_truth_neither_slides_nor_penetrates(walk) -> None:
    soles, feet = _feet(walk, walk.root_pos)
    assert walk.contact.mean() > 0.5
    assert m.foot_sliding_mm(soles, feet, walk.contact) < 0.5
    assert m.foot_penetration_mm(soles) < 0.1


def test_a_dragged_body_slides_by_the_drag_and_a_lowered_one_penetrates(walk) -> None:
    drag = walk.root_pos + np.arange(walk.num_frames)[:, None] * [0.004, -0.003, 0.0]
    soles, feet = _feet(walk, drag)
    # each contact point gains 5 mm per frame; the truth's own motion adds under 0.5 mm
    assert m.foot_sliding_mm(soles, feet, walk.contact) == pytest.approx(5.0, abs=0.5)
    low = walk.root_pos - [0.0, 0.0, 0.01]
    soles, _ = _feet(walk, low)
    # a foot's lowest point is 10 mm under the floor where it was on it, less in the frames
    # around touch-down and lift-off
    assert 6.0 < m.foot_penetration_mm(soles) <= 10.0


def test_sliding_needs_contact_frames(walk) -> None:
    soles, feet = _feet(walk, walk.root_pos)
    assert np.isnan(m.foot_sliding_mm(soles, feet, np.zeros_like(walk.contact)))
