"""`grip bench render`: preview frames per second on the CPU (llvmpipe), rendering alone and
with H.264 encoding, with where the time of a frame goes."""

from __future__ import annotations

import os
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

from services.render.encode import Mp4Writer
from services.render.gl import gl_renderer_name, offscreen_renderer, pyrender_module
from services.render.overlay import Overlay
from services.render.scene import PreviewScene
from services.render.synthetic import walking_result
from services.render.video import FPS, HEIGHT, WIDTH, frames, plan, render_video

WARMUP_FRAMES = 10


def _render_breakdown(p: Any, width: int, height: int) -> tuple[dict[str, float], int]:
    """Mean ms per frame of posing the scene, pyrender's render call, and the overlay; and the
    number of draw calls per frame."""
    pr = pyrender_module()
    renderer = offscreen_renderer(width, height)
    scene = PreviewScene(pr, p.figure, width / height, p.camera.yfov)
    over = Overlay(width, height, p.inp.duration_s)
    flags = pr.RenderFlags.FLAT
    spent = {"pose_ms": 0.0, "render_ms": 0.0, "overlay_ms": 0.0}
    n = len(p.idx)
    track = p.track()
    for k in range(n):
        t0 = time.perf_counter()
        scene.show(track, p.camera, k)
        t1 = time.perf_counter()
        color, _ = renderer.render(scene.scene, flags=flags)
        frame = np.array(color)
        t2 = time.perf_counter()
        over.apply(frame, k / FPS, bool(track.recovered[k]))
        t3 = time.perf_counter()
        spent["pose_ms"] += t1 - t0
        spent["render_ms"] += t2 - t1
        spent["overlay_ms"] += t3 - t2
    # the same render call with nothing but the camera: clear, MSAA resolve, readback
    empty = pr.Scene(bg_color=(1.0, 1.0, 1.0, 1.0))
    empty.add(pr.PerspectiveCamera(yfov=p.camera.yfov, aspectRatio=width / height),
              pose=p.camera.pose(0))
    renderer.render(empty, flags=flags)
    t = time.perf_counter()
    for _ in range(n):
        renderer.render(empty, flags=flags)
    spent["empty_scene_render_ms"] = (time.perf_counter() - t)
    draws = sum(len(m.primitives) for m in scene.scene.meshes)
    return {k: round(1000 * v / n, 3) for k, v in spent.items()}, draws


def bench(seconds: float = 10.0, width: int = WIDTH, height: int = HEIGHT) -> dict[str, Any]:
    """Measure on a synthetic walk of `seconds` (video frames = seconds × 30)."""
    load_before = os.getloadavg()[0]
    p = plan(walking_result(seconds + 0.5, recovered=(seconds / 2, seconds / 2 + 1)), seconds)
    n = len(p.idx)
    gl_name = gl_renderer_name(width, height)
    for i, _ in enumerate(frames(p, width, height)):  # warm up: shaders, buffers
        if i + 1 >= WARMUP_FRAMES:
            break

    t = time.perf_counter()
    rendered = [f for f in frames(p, width, height)]
    render_s = time.perf_counter() - t

    with tempfile.TemporaryDirectory() as tmp:
        t = time.perf_counter()
        with Mp4Writer(Path(tmp) / "encode.mp4", width, height, FPS) as video:
            for f in rendered:
                video.write(f)
        encode_s = time.perf_counter() - t
        info = render_video(p.inp, Path(tmp) / "preview.mp4", seconds, width=width,
                            height=height)
    del rendered
    parts, draws = _render_breakdown(p, width, height)
    return {"width": width, "height": height, "frames": n, "gl_renderer": gl_name,
            "cpus": os.cpu_count(), "load_average_before": round(load_before, 2),
            "render_fps": round(n / render_s, 1), "encode_fps": round(n / encode_s, 1),
            "render_encode_fps": round(n / info.wall_s, 1),
            "render_encode_wall_s": info.wall_s, "video_bytes": info.size_bytes,
            "draw_calls": draws, "per_frame_ms": parts}


def limits(r: dict[str, Any]) -> str:
    """What bounds the frame rate, in words, from a bench() result."""
    ms = r["per_frame_ms"]
    total = ms["pose_ms"] + ms["render_ms"] + ms["overlay_ms"]
    fixed = min(ms["empty_scene_render_ms"], ms["render_ms"])
    draws = ms["render_ms"] - fixed
    n = r["draw_calls"]
    return (f"a frame takes {total:.1f} ms: pyrender's render call {ms['render_ms']:.1f} ms "
            f"(of which {fixed:.1f} ms is the fixed cost of a frame — clear, 4× MSAA resolve, "
            f"colour read back — and {draws:.1f} ms for {n} draw calls, "
            f"{draws / max(n, 1):.2f} ms each: llvmpipe rasterising plus pyrender's and "
            "PyOpenGL's Python work per call, the larger part in a profile), posing "
            f"{ms['pose_ms']:.1f} ms, overlay {ms['overlay_ms']:.1f} ms. Encoding (libx264 "
            f"veryfast, {r['encode_fps']:.0f} frames/s alone) runs in ffmpeg's own process "
            "beside the rendering: with encoding the two share the CPU cores.")
