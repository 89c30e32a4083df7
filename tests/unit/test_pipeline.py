"""services.pipeline.process: a chosen subset of the stages, in order, and a checked RESULT."""

from pathlib import Path

import numpy as np
import pytest

from services import pipeline
from services.result import Result
from services.result.spill import _mapping_of
from services.sensors.example import standing_session
from services.sensors.format import write_session


def test_process_runs_only_the_stages_asked_for(tmp_path: Path) -> None:
    path = write_session(standing_session(2.0), tmp_path / "standing.npz")
    seen: list[str] = []
    out = pipeline.process(path, on_progress=lambda name, _f: seen.append(name),
                           stages=["analysis", "kinematics", "validate"])
    assert list(out.timings) == ["validate", "kinematics", "analysis"]  # STAGES order
    assert "dynamics" not in seen and "render" not in seen
    assert isinstance(out.arrays, Result) and "torque" not in out.arrays
    assert out.arrays.num_frames == 120 and "gait" in out.metrics
    # the per-frame arrays are a temporary file's, mapped, not whole-session buffers
    assert all(_mapping_of(out.arrays[k]) is not None for k in out.arrays.frames())
    back = Result.load(out.save(tmp_path / "result.npz"))
    assert set(back) == set(out.arrays)
    assert all(np.array_equal(back[k], out.arrays[k]) for k in back)


def test_an_unknown_stage_is_named() -> None:
    with pytest.raises(ValueError, match="unknown stage.*physics.*the stages are validate"):
        pipeline.process(Path("unused.npz"), stages=["physics"])


def test_grip_process_runs_torch_on_the_threads_the_settings_give(tmp_path: Path,
                                                                  monkeypatch) -> None:
    import torch
    from typer.testing import CliRunner

    from services.cli.main import app
    from services.settings import get_settings

    path = write_session(standing_session(2.0), tmp_path / "standing.npz")
    before = torch.get_num_threads()
    try:
        for env, want in (("0", 2), ("1", 1)):  # 0: torch's default left alone
            torch.set_num_threads(2)
            monkeypatch.setenv("GRIP_TORCH_THREADS", env)
            get_settings.cache_clear()
            r = CliRunner().invoke(app, ["process", str(path), "--out",
                                         str(tmp_path / f"r{env}.npz")])
            assert r.exit_code == 0, r.output
            assert torch.get_num_threads() == want
    finally:
        torch.set_num_threads(before)
        get_settings.cache_clear()
