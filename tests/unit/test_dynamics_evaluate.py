"""The DynamicsNet evaluation's oracle row: the QP base fed the session's true kinematics."""

from __future__ import annotations

import numpy as np

from services.dynamics.evaluate import ROWS, oracle_reference, score
from services.sensors.dataset import synthesize
from services.sensors.format import read_session


def test_oracle_reference_is_the_truth(tmp_path) -> None:
    (path,) = synthesize(tmp_path, sequences=1, seconds=2, seed=5, workers=1, progress=False)
    s = read_session(path)
    ref = oracle_reference(s, path.name)
    tr = s.truth
    assert ref.num_frames == tr["truth_root_pos"].shape[0]
    assert np.allclose(ref.local_quat, tr["truth_joint_quat"])
    # the truth's own pose on its own path scores zero against itself
    truth_as_result = {"root_pos": tr["truth_root_pos"], "joint_quat": ref.local_quat,
                       "joint_pos": tr["truth_joint_pos"]}
    row = score(truth_as_result, s)
    assert row["g_mpjpe_mm"] < 1.0
    assert row["pa_mpjpe_mm"] < 1.0
    assert "o" in ROWS
