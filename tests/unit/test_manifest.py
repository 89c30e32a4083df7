"""The weights manifest's model version names the checkpoints a run on each physics base uses."""

from __future__ import annotations

import pytest

from services.weights.manifest import model_version, update_entry


def test_the_model_version_names_the_checkpoints_of_the_base_that_runs(tmp_path):
    for name, sha in (("kinematics", "k" * 64), ("dynamics", "p" * 64), ("dynamics_qp", "q" * 64)):
        update_entry(tmp_path, name, {"sha256": sha})
    assert model_version(tmp_path, "qp") == "kinematics@kkkkkkkkkk+dynamics_qp@qqqqqqqqqq"
    assert model_version(tmp_path, "policy") == "kinematics@kkkkkkkkkk+dynamics@pppppppppp"
    with pytest.raises(ValueError, match="'pd' is not one of"):
        model_version(tmp_path, "pd")
