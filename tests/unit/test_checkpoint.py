"""Network files (services.weights.checkpoint): loading a shipped one, the resume check."""

from pathlib import Path

import pytest
import torch

from services.weights.checkpoint import check_resumable, load_network

CKPT = Path("run.ckpt")


def test_equal_settings_resume_and_overridable_ones_may_change() -> None:
    check_resumable({"lr": 1e-4, "minutes": 10}, {"lr": 1e-4, "minutes": 90}, ("minutes",), CKPT)


def test_a_changed_setting_is_named() -> None:
    with pytest.raises(ValueError, match=r"run.ckpt was made with other settings \(lr\)"):
        check_resumable({"lr": 1e-4}, {"lr": 1e-5}, (), CKPT)


def test_a_setting_added_since_takes_its_legacy_value() -> None:
    legacy = {"anchor_xy": False}
    check_resumable({"lr": 1e-4}, {"lr": 1e-4, "anchor_xy": False}, (), CKPT, legacy)
    with pytest.raises(ValueError, match="anchor_xy"):
        check_resumable({"lr": 1e-4}, {"lr": 1e-4, "anchor_xy": True}, (), CKPT, legacy)
    # a checkpoint that has the key keeps its own value
    check_resumable({"lr": 1e-4, "anchor_xy": True}, {"lr": 1e-4, "anchor_xy": True}, (), CKPT,
                    legacy)


def test_load_network_checks_the_file_and_its_kind(tmp_path: Path) -> None:
    with pytest.raises(FileNotFoundError, match="grip train dynamics"):
        load_network(tmp_path / "none.pt", "dynamics")
    path = tmp_path / "k.pt"
    torch.save({"kind": "kinematics", "config": {}}, path)
    assert load_network(path, "kinematics")["config"] == {}
    with pytest.raises(ValueError, match="is not a DynamicsNet checkpoint"):
        load_network(path, "dynamics")
    torch.save([1, 2], path)
    with pytest.raises(ValueError, match="is not a KinematicsNet checkpoint"):
        load_network(path, "kinematics")
