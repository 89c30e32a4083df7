"""The example session of `grip demo`: a straight walk with steady strides on both sides."""

from __future__ import annotations

import numpy as np
import pytest

from services.analysis.gait import analyse
from services.cli.demo import example_session
from services.motion.example import straight_walk
from services.sensors.format import read_session


def test_the_example_walk_has_steady_strides_on_both_sides() -> None:
    m = straight_walk(2, 10.0)
    assert m.num_frames == 600
    assert np.array_equal(straight_walk(2, 10.0).root_pos, m.root_pos)  # deterministic
    pos, _ = m.global_pose()
    g = analyse({"fps": np.array(m.fps), "root_pos": m.root_pos, "joint_quat": m.local_quat,
                 "joint_pos": pos, "contact": m.contact.astype(float)})
    assert g["left"]["n_strides"] >= 3 and g["right"]["n_strides"] >= 3
    path = np.linalg.norm(m.root_pos[-1, :2] - m.root_pos[0, :2])
    assert path > 4.0  # walking, not standing: 10 s at a self-selected speed


def test_example_session_is_a_valid_session(tmp_path) -> None:
    p = example_session(tmp_path, 3.0)
    s = read_session(p)
    assert s.fps == 60.0 and s.insole_grf.shape[0] == 180


def test_straight_walk_refuses_a_length_it_cannot_walk() -> None:
    with pytest.raises(ValueError, match="seconds"):
        straight_walk(2, 1.0)
