"""The resume check of training checkpoints (services.weights.checkpoint.check_resumable)."""

from pathlib import Path

import pytest

from services.weights.checkpoint import check_resumable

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
