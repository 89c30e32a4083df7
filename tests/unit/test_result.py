"""The RESULT contract: one typed object, its archive, its checks."""

from pathlib import Path

import numpy as np
import pytest

from services.result import FRAME_FIELDS, RESULT_NAME, Result, ResultInvalid, SubjectSize


def _arrays(T: int = 5) -> dict[str, np.ndarray]:
    rng = np.random.default_rng(0)
    return {"fps": np.array(60.0), "root_pos": rng.normal(size=(T, 3)).astype(np.float32),
            "joint_quat": np.tile(np.float32([1, 0, 0, 0]), (T, 24, 1)),
            "joint_pos": rng.normal(size=(T, 24, 3)).astype(np.float32),
            "grf": np.zeros((T, 2, 3), np.float32), "source": np.zeros(T, np.float32),
            "subject_mass_kg": np.array(70.0), "qp_control_s": np.array(0.25)}


def test_save_and_load_keep_every_array_as_written(tmp_path: Path) -> None:
    a = _arrays()
    path = Result.from_arrays(a).save(tmp_path / RESULT_NAME)
    back = Result.load(path)
    assert set(back) == set(a)
    for k, v in a.items():
        assert back[k].dtype == v.dtype and np.array_equal(back[k], v), k
    with np.load(path, allow_pickle=False) as z:  # a plain archive, one array per name
        assert sorted(z.files) == sorted(a)
    assert Result.load(path.read_bytes())["qp_control_s"] == 0.25
    assert back.rate_hz == 60.0 and back.num_frames == 5 and back.mass_kg == 70.0
    assert back.height_m is None and "torque" not in back and back.get("torque") is None
    frames = back.frames()
    assert list(frames) == [k for k in FRAME_FIELDS if k in a]
    assert all(f.dtype == np.float32 for f in frames.values())
    assert all(np.array_equal(frames[k], a[k].astype(np.float32)) for k in frames)


@pytest.mark.parametrize(("change", "message"), [
    (lambda a: a.pop("joint_pos"), "lacks the RESULT arrays joint_pos"),
    (lambda a: a.update(grf=np.zeros((4, 2, 3))), "'grf' has 4 frames; the others have 5"),
    (lambda a: a.update(source=np.array(0.0)), "'source' is a scalar"),
    (lambda a: a.update(fps=np.array([60.0, 30.0])), "'fps' must be one finite number"),
    (lambda a: a.update(fps=np.array(-1.0)), "fps=-1.0 must be positive"),
    (lambda a: a.update(contact=np.array(["a"] * 5)), "'contact' is not numeric"),
])
def test_a_broken_result_is_refused_naming_the_array(change, message) -> None:
    a = _arrays()
    change(a)
    with pytest.raises(ResultInvalid, match=message):
        Result.from_arrays(a)


def test_load_names_the_file_it_refuses(tmp_path: Path) -> None:
    with pytest.raises(ResultInvalid, match="no such file"):
        Result.load(tmp_path / "missing.npz")
    junk = tmp_path / "junk.npz"
    junk.write_bytes(b"not a zip")
    with pytest.raises(ResultInvalid, match=f"{junk}: not a RESULT.npz archive"):
        Result.load(junk)
    bare = tmp_path / "bare.npz"
    np.savez(bare, fps=np.array(60.0))
    with pytest.raises(ResultInvalid, match=f"{bare}: lacks the RESULT arrays root_pos"):
        Result.load(bare)


def test_the_subject_is_one_typed_object() -> None:
    a = Result.from_arrays({**_arrays(), "subject_height_m": np.array(1.7)})
    assert a.subject == SubjectSize(height_m=1.7, mass_kg=70.0)
    assert Result.from_arrays({k: v for k, v in _arrays().items() if k != "subject_mass_kg"}
                              ).subject == SubjectSize()
    assert SubjectSize(1.7, np.float32(70)).mass_kg == 70.0
    for bad in ({"height_m": 0.0}, {"mass_kg": float("nan")}, {"height_m": "1.7"}):
        with pytest.raises(ValueError, match="must be a positive number or None"):
            SubjectSize(**bad)
    assert SubjectSize.given(None) == SubjectSize()
    with pytest.raises(TypeError, match="must be a SubjectSize or None, not dict"):
        SubjectSize.given({"height_m": 1.7, "mass_kg": 70.0})
