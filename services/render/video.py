"""The preview video of a RESULT: render every video frame offscreen, draw the overlay, encode."""

from __future__ import annotations

import time
from collections.abc import Callable, Iterator
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np

from services.render.camera import CameraPath, follow_camera
from services.render.encode import Mp4Writer
from services.render.figure import Figure, FigureTrack, figure_track
from services.render.gl import offscreen_renderer, pyrender_module
from services.render.mesh import MeshScene
from services.render.overlay import Overlay
from services.render.result import RenderInput, render_input

WIDTH, HEIGHT, FPS = 640, 360, 30.0
# no multisampling: on llvmpipe 4× (2× costs the same) more than doubled a frame's CPU time;
# the grid's lines are smoothed and fade with distance instead (services/render/scene.py)
SAMPLES = 0
DEFAULT_SECONDS = 60.0
CHUNK_FRAMES = 900  # part transforms are computed this many video frames at a time
PROGRESS_EVERY = 30  # video frames between progress reports (and cancellation checks)


@dataclass(frozen=True)
class VideoInfo:
    """What render_video wrote."""

    path: str
    frames: int
    seconds: float
    width: int
    height: int
    fps: float
    size_bytes: int
    wall_s: float

    def as_dict(self) -> dict[str, Any]:
        return asdict(self)


@dataclass(frozen=True)
class Plan:
    """The frames of one video: result frame indices, the camera path and the figure."""

    inp: RenderInput
    idx: np.ndarray
    camera: CameraPath
    figure: Figure

    @property
    def seconds(self) -> float:
        return len(self.idx) / FPS

    def track(self, start: int = 0, stop: int | None = None) -> FigureTrack:
        """Part transforms of video frames start … stop − 1."""
        sl = slice(start, len(self.idx) if stop is None else stop)
        return figure_track(self.figure, self.inp, self.idx[sl], self.camera.eye[sl])


def plan(arrays: dict[str, Any] | RenderInput, seconds: float | None, fps: float = FPS) -> Plan:
    """Everything a video needs before rendering (raises ValueError for a bad RESULT)."""
    if seconds is not None and not seconds > 0:
        raise ValueError(f"seconds={seconds} must be positive (or None for the whole session)")
    inp = arrays if isinstance(arrays, RenderInput) else render_input(arrays)
    idx = inp.frame_indices(seconds, fps)
    return Plan(inp, idx, follow_camera(inp, idx), Figure.of(inp))


def frames(p: Plan, width: int = WIDTH, height: int = HEIGHT, overlay: bool = True,
           scene_type: type[Any] = MeshScene, renderer: Any = None) -> Iterator[np.ndarray]:
    """The video's frames (RGB uint8, height×width×3), rendered in this process by a
    `scene_type` scene (MeshScene; PartsScene for comparison) with `renderer` (default this
    process's offscreen renderer)."""
    pr = pyrender_module()
    renderer = renderer or offscreen_renderer(width, height, samples=SAMPLES)
    scene = scene_type(pr, p.figure, width / height, p.camera.yfov)
    over = Overlay(width, height, p.inp.duration_s) if overlay else None
    flags = pr.RenderFlags.FLAT
    for start in range(0, len(p.idx), CHUNK_FRAMES):
        track = p.track(start, start + CHUNK_FRAMES)
        for j in range(len(track.recovered)):
            scene.show(track, p.camera, j, start + j)
            frame = np.array(scene.render(renderer, flags))  # pyrender's is a read-only view
            if over is not None:
                over.apply(frame, float(p.idx[start + j]) / p.inp.fps, bool(track.recovered[j]))
            yield frame


def render_video(arrays: dict[str, Any] | RenderInput, out: Path,
                 seconds: float | None = DEFAULT_SECONDS,
                 progress: Callable[[float], None] | None = None,
                 width: int = WIDTH, height: int = HEIGHT, fps: float = FPS) -> VideoInfo:
    """Write the preview MP4 of a RESULT's first `seconds` (None: the whole session) to `out`.

    `progress(fraction)` is called as frames are done; an exception it raises stops the video
    (nothing is left at `out`).
    """
    t0 = time.perf_counter()
    p = plan(arrays, seconds, fps)
    n = len(p.idx)
    with Mp4Writer(out, width, height, fps) as video:
        for k, frame in enumerate(frames(p, width, height)):
            video.write(frame)
            if progress is not None and (k + 1) % PROGRESS_EVERY == 0:
                progress((k + 1) / n)
    if progress is not None and n % PROGRESS_EVERY:
        progress(1.0)
    return VideoInfo(path=str(out), frames=n, seconds=n / fps, width=width, height=height,
                     fps=fps, size_bytes=Path(out).stat().st_size,
                     wall_s=round(time.perf_counter() - t0, 3))
