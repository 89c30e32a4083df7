"""Process one session end to end, in-process, stage by stage.

The CLI (`grip process`) and the Celery worker both call `process`. Each stage is a function of
the `Context` built so far; `STAGES` lists them in order. A new stage is a module in services/
and one entry here.

The last stage, render, draws the preview video from the finished results. `process` runs it
only when given a video path (`grip process --video`); the platform runs it as its own task on
the stored RESULT instead (`render_result`), on a queue of its own.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from services.result import Result, SubjectSize
from services.result.spill import ResultSpill, release

Progress = Callable[[str, float], None]
StageProgress = Callable[[float], None]


class PipelineCancelled(RuntimeError):  # noqa: N818 (the name is the contract)
    """The run was cancelled between stages."""


@dataclass
class Context:
    """What the stages have produced so far."""

    session_path: Path
    video_path: Path | None = None  # where the render stage writes the preview MP4
    session: Any = None
    kinematics: Any = None
    arrays: dict[str, np.ndarray] = field(default_factory=dict)
    metrics: dict[str, Any] = field(default_factory=dict)
    frames: ResultSpill | None = None  # the per-frame arrays' file (`arrays` maps them)


@dataclass
class PipelineResult:
    """The RESULT (services.result), metrics, stage timings, model version."""

    arrays: Result
    metrics: dict[str, Any]
    timings: dict[str, float]
    model_version: str

    def save(self, path: Path) -> Path:
        """Write the RESULT archive (atomically)."""
        return self.arrays.save(path)


def _validate(ctx: Context, progress: StageProgress) -> None:
    from services.sensors.format import load_session

    # the stages never use a truth the session carries (it is frames long): left unread
    ctx.session = load_session(ctx.session_path, truth=False)
    s = ctx.session
    ctx.metrics["session"] = {"frames": s.num_frames, "fps": s.fps,
                              "duration_s": round(s.duration, 3)}


def _kinematics(ctx: Context, progress: StageProgress) -> None:
    from services.body.skeleton import KEY_JOINTS, Skeleton
    from services.kinematics.infer import CHUNK_FRAMES, estimate_stream
    from services.sensors.odometry import positions

    s = ctx.session
    est = estimate_stream(s, spill=True)  # the outputs on disk, read back per window
    ctx.kinematics = est
    ctx.metrics["kinematics"] = {"network_filled": est.network_filled, "notes": list(est.notes)}
    skel = Skeleton(s.meta.subject.height_m)
    T = s.num_frames
    # Without physics the global trajectory is the integrated root velocity (the kinematic
    # baseline); the dynamics stage replaces root_pos, joint_pos and adds torques and GRF.
    first = est.frames(slice(0, 1))
    start = np.array([0.0, 0.0, -first.joint_rel[0, :, 2].min() + skel.ankle_height])
    root = start[None] + positions(est.key_vel[:, KEY_JOINTS.index(0)], est.fps)
    frames = _frames(ctx, T)
    for a in range(0, T, CHUNK_FRAMES):  # the pose a chunk at a time, into the file
        k = slice(a, a + CHUNK_FRAMES)
        local = est.frames(k).local_quat
        frames(a, {"root_pos": root[k], "joint_quat": local,
                   "joint_pos": skel.fk(local, root[k])[0], "contact": s.insole_contact[k],
                   "source": np.zeros(local.shape[0])})
    ctx.arrays.update(frames.arrays())
    ctx.arrays.update({
        "fps": np.array(s.fps),
        "subject_height_m": np.array(s.meta.subject.height_m),
        "subject_mass_kg": np.array(s.meta.subject.mass_kg),
    })


def _frames(ctx: Context, num_frames: int) -> ResultSpill:
    """The run's per-frame RESULT arrays (in a temporary file), made by the first stage that
    writes them."""
    if ctx.frames is None:
        ctx.frames = ResultSpill(num_frames)
    return ctx.frames


def _dynamics(ctx: Context, progress: StageProgress) -> None:
    from services.analysis.gait import recovered_stretches
    from services.dynamics.rollout import rollout_windows, shipped_dynamics
    from services.dynamics.windows import session_windows, spans

    T = ctx.session.num_frames
    # a window of the reference at a time; the simulated frames overwrite the kinematic
    # baseline's in the file as they are final
    windows = session_windows(ctx.kinematics, ctx.session, spans(T))
    frames = _frames(ctx, T)
    out = rollout_windows(windows, T, shipped_dynamics(), frames, progress=progress)
    ctx.kinematics = None  # the estimate is frames long; nothing after this stage needs it
    ctx.arrays.update(frames.arrays())
    ctx.arrays.update(out)
    src = ctx.arrays["source"]
    # recoveries: stretches of recovered frames (falls within a second of each other share one)
    ctx.metrics["dynamics"] = {"frames_simulated_pct": round(100 * float((src == 0).mean()), 2),
                               "recoveries": recovered_stretches(src)}


def _analysis(ctx: Context, progress: StageProgress) -> None:
    from services.analysis.gait import analyse

    s = ctx.session.meta.subject
    ctx.metrics["gait"] = analyse(ctx.arrays, SubjectSize(s.height_m, s.mass_kg))
    # the quality notes: the kinematic estimate's (how far the walking speed is measured) first
    ctx.metrics["gait"]["notes"][:0] = ctx.metrics.get("kinematics", {}).get("notes", [])
    for v in ctx.arrays.values():  # what the analysis read of the file goes back to it
        release(v)


def _render(ctx: Context, progress: StageProgress) -> None:
    from services.render import render_video
    from services.settings import get_settings

    if ctx.video_path is None:
        raise ValueError("the render stage needs a video path")
    seconds = get_settings().render_seconds
    render_video(ctx.arrays, ctx.video_path, seconds=seconds if seconds > 0 else None,
                 progress=progress)


STAGES: list[tuple[str, Callable[[Context, StageProgress], None]]] = [
    ("validate", _validate),
    ("kinematics", _kinematics),
    ("dynamics", _dynamics),
    ("analysis", _analysis),
    ("render", _render),
]
RENDER_STAGE = "render"  # its own task on its own queue in the platform (workers/)


def _report(on_progress: Progress | None, name: str, index: int, count: int,
            fraction: float) -> None:
    """Overall progress of stage `index` of `count` when it is `fraction` done."""
    if on_progress is not None:
        on_progress(name, (index + fraction) / count)


def use_torch_threads() -> None:
    """Limit torch's intra-op threads to settings.torch_threads (0 leaves torch's default): on
    a machine shared with other work, more threads than free cores slow KinematicsNet many
    times over."""
    from services.settings import get_settings

    threads = get_settings().torch_threads
    if threads > 0:
        import torch

        torch.set_num_threads(threads)


def load_models() -> None:
    """Load every stage's shipped weights now (a worker does this once per process)."""
    from services.dynamics.rollout import shipped_dynamics
    from services.kinematics.infer import shipped_model

    shipped_model()
    shipped_dynamics()


def stage_names() -> list[str]:
    return [name for name, _ in STAGES]


def stage_start(name: str) -> float:
    """The overall progress (0–1) at which stage `name` starts."""
    return stage_names().index(name) / len(STAGES)


def _stage_progress(on_progress: Progress | None, cancelled: Callable[[], bool] | None,
                    name: str, index: int, count: int) -> StageProgress:
    """A stage's progress callback; it also stops the stage once `cancelled()` is true (the
    stages that report as they go are stopped within, the others at their end)."""
    def report(fraction: float) -> None:
        if cancelled is not None and cancelled():
            raise PipelineCancelled(f"cancelled in stage {name}")
        _report(on_progress, name, index, count, fraction)

    return report


def _run_stages(ctx: Context, names: list[str], on_progress: Progress | None,
                cancelled: Callable[[], bool] | None) -> dict[str, float]:
    """Run the stages `names` (in STAGES order) on `ctx`; returns their wall times, s.

    Progress is overall: stage i of STAGES spans i/n … (i+1)/n, whichever stages run here;
    ("done", 1.0) is reported once the last stage has run."""
    timings: dict[str, float] = {}
    n = len(STAGES)
    for i, (name, fn) in enumerate(STAGES):
        if name not in names:
            continue
        if cancelled is not None and cancelled():
            raise PipelineCancelled(f"cancelled before stage {name}")
        if on_progress:
            on_progress(name, i / n)
        t = time.perf_counter()
        fn(ctx, _stage_progress(on_progress, cancelled, name, i, n))
        timings[name] = round(time.perf_counter() - t, 4)
    if on_progress and STAGES[-1][0] in names:
        on_progress("done", 1.0)
    return timings


def process(session_path: Path, on_progress: Progress | None = None,
            cancelled: Callable[[], bool] | None = None,
            video: Path | None = None, stages: list[str] | None = None) -> PipelineResult:
    """Run the stages on a session file; reports (stage, overall progress 0–1) as it goes.

    The render stage runs only when `video` is given (the preview MP4 is written there);
    without it the run ends after analysis at progress (n − 1)/n, and the platform renders the
    stored result later with `render_result`. `stages` runs only those (in STAGES order; the
    lab's kinematic baseline leaves dynamics out). Raises services.sensors.format.SessionInvalid
    for bad input, ValueError for an unknown stage and PipelineCancelled when `cancelled()`
    turns true.
    """
    from services.settings import get_settings
    from services.weights.manifest import model_version

    ctx = Context(session_path=Path(session_path), video_path=video)
    names = [n for n in stage_names() if video is not None or n != RENDER_STAGE]
    if stages is not None:
        unknown = sorted(set(stages) - set(stage_names()))
        if unknown:
            raise ValueError(f"unknown stage(s) {', '.join(unknown)}; the stages are "
                             + ", ".join(stage_names()))
        names = [n for n in names if n in stages]
    timings = _run_stages(ctx, names, on_progress, cancelled)
    ctx.metrics["timings_s"] = timings
    settings = get_settings()
    return PipelineResult(arrays=Result.from_arrays(ctx.arrays), metrics=ctx.metrics,
                          timings=timings, model_version=model_version(
                              settings.weights_dir, settings.dynamics_base))


def render_result(arrays: Mapping[str, np.ndarray], video: Path,
                  on_progress: Progress | None = None,
                  cancelled: Callable[[], bool] | None = None) -> dict[str, float]:
    """The render stage alone, on a finished run's RESULT (or its arrays by name): writes
    the preview MP4 to `video`; reports overall progress from (n − 1)/n to ("done", 1.0).
    Returns the stage timing {"render": s}. Raises PipelineCancelled when cancelled."""
    ctx = Context(session_path=Path(), video_path=Path(video), arrays=dict(arrays))
    return _run_stages(ctx, [RENDER_STAGE], on_progress, cancelled)
