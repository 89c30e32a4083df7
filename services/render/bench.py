"""`grip bench render`: preview frames per second on the CPU (llvmpipe), the one-mesh scene the
video uses beside the previous one-node-per-part scene, measured in one run (paired: the two
render the same frames in alternating blocks, each with its own renderer, so that a change of
load on the machine falls on both); then rendering with H.264 encoding, and where the time of
a frame goes."""

from __future__ import annotations

import os
import statistics
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

from services.render.encode import Mp4Writer
from services.render.gl import (
    PYRENDER_SAMPLES,
    gl_renderer_name,
    offscreen_renderer,
    pyrender_module,
)
from services.render.mesh import MeshScene
from services.render.overlay import Overlay
from services.render.scene import PartsScene
from services.render.synthetic import walking_result
from services.render.video import FPS, HEIGHT, SAMPLES, WIDTH, Plan, frames, plan, render_video

WARMUP_FRAMES = 10
SCENES: dict[str, type[Any]] = {"one_mesh": MeshScene, "parts": PartsScene}
BASELINE_SLOT = 1  # the previous scene renders with a renderer of its own
# per scene: the samples per pixel it draws with (the previous renderer: pyrender's 4×)
SCENE_SAMPLES = {"one_mesh": SAMPLES, "parts": PYRENDER_SAMPLES}


def _renderer(name: str, width: int, height: int) -> Any:
    return offscreen_renderer(width, height, slot=BASELINE_SLOT if name == "parts" else 0,
                              samples=SCENE_SAMPLES[name])


def paired_fps(p: Plan, width: int, height: int, rounds: int) -> dict[str, Any]:
    """Frames/s of each scene over `rounds` alternating blocks of the whole plan (overlay
    included, as the video draws it); the ratio one_mesh / parts per round."""
    for name, scene in SCENES.items():  # warm up: shaders, buffers
        for i, _ in enumerate(frames(p, width, height, scene_type=scene,
                                     renderer=_renderer(name, width, height))):
            if i + 1 >= WARMUP_FRAMES:
                break
    seconds: dict[str, list[float]] = {name: [] for name in SCENES}
    cpu: dict[str, float] = dict.fromkeys(SCENES, 0.0)
    order = list(SCENES)
    for r in range(rounds):
        for name in order if r % 2 == 0 else order[::-1]:
            t, c = time.perf_counter(), time.process_time()
            for _ in frames(p, width, height, scene_type=SCENES[name],
                            renderer=_renderer(name, width, height)):
                pass
            seconds[name].append(time.perf_counter() - t)
            cpu[name] += time.process_time() - c
    n = len(p.idx)
    ratios = [b / a for a, b in zip(seconds["one_mesh"], seconds["parts"], strict=True)]
    return {"fps": {name: round(n * rounds / sum(s), 1) for name, s in seconds.items()},
            # CPU time of this process (llvmpipe's threads included) per frame: what a frame
            # costs, whatever else the machine runs
            "cpu_ms_per_frame": {name: round(1000 * c / (n * rounds), 2)
                                 for name, c in cpu.items()},
            "fps_per_round": {name: [round(n / x, 1) for x in s] for name, s in seconds.items()},
            "speedup_median": round(statistics.median(ratios), 2),
            "speedup_range": [round(min(ratios), 2), round(max(ratios), 2)]}


def _render_breakdown(p: Plan, name: str, width: int, height: int) -> dict[str, float]:
    """Mean ms per frame of posing the scene, the render call and the overlay, for scene
    `name`; and of the same render call with nothing but the camera (clear, MSAA resolve,
    colour read back)."""
    pr = pyrender_module()
    renderer = _renderer(name, width, height)
    scene = SCENES[name](pr, p.figure, width / height, p.camera.yfov)
    over = Overlay(width, height, p.inp.duration_s)
    flags = pr.RenderFlags.FLAT
    spent = {"pose_ms": 0.0, "render_ms": 0.0, "overlay_ms": 0.0}
    n = len(p.idx)
    track = p.track()
    for k in range(n):
        t0 = time.perf_counter()
        scene.show(track, p.camera, k)
        t1 = time.perf_counter()
        frame = np.array(scene.render(renderer, flags))
        t2 = time.perf_counter()
        over.apply(frame, k / FPS, bool(track.recovered[k]))
        t3 = time.perf_counter()
        spent["pose_ms"] += t1 - t0
        spent["render_ms"] += t2 - t1
        spent["overlay_ms"] += t3 - t2
    empty = pr.Scene(bg_color=(1.0, 1.0, 1.0, 1.0))
    empty.add(pr.PerspectiveCamera(yfov=p.camera.yfov, aspectRatio=width / height),
              pose=p.camera.pose(0))
    renderer.render(empty, flags=flags)
    t = time.perf_counter()
    for _ in range(n):
        renderer.render(empty, flags=flags)
    spent["empty_scene_render_ms"] = time.perf_counter() - t
    out = {k: round(1000 * v / n, 3) for k, v in spent.items()}
    out["draw_calls"] = sum(len(m.primitives) for m in scene.scene.meshes)
    out["samples"] = SCENE_SAMPLES[name]
    return out


def bench(seconds: float = 6.0, width: int = WIDTH, height: int = HEIGHT, rounds: int = 4
          ) -> dict[str, Any]:
    """Measure on a synthetic walk of `seconds` (video frames = seconds × 30)."""
    load_before = os.getloadavg()[0]
    p = plan(walking_result(seconds + 0.5, recovered=(seconds / 2, seconds / 2 + 1)), seconds)
    n = len(p.idx)
    gl_name = gl_renderer_name(width, height)
    paired = paired_fps(p, width, height, rounds)

    rendered = list(frames(p, width, height))
    with tempfile.TemporaryDirectory() as tmp:
        t = time.perf_counter()
        with Mp4Writer(Path(tmp) / "encode.mp4", width, height, FPS) as video:
            for f in rendered:
                video.write(f)
        encode_s = time.perf_counter() - t
        info = render_video(p.inp, Path(tmp) / "preview.mp4", seconds, width=width,
                            height=height)
    del rendered
    parts = {name: _render_breakdown(p, name, width, height) for name in SCENES}
    return {"width": width, "height": height, "frames": n, "rounds": rounds,
            "gl_renderer": gl_name, "cpus": os.cpu_count(),
            "load_average_before": round(load_before, 2),
            "load_average_after": round(os.getloadavg()[0], 2),
            "render_fps": paired["fps"]["one_mesh"],
            "previous_render_fps": paired["fps"]["parts"], **paired,
            "encode_fps": round(n / encode_s, 1),
            "render_encode_fps": round(n / info.wall_s, 1),
            "render_encode_wall_s": info.wall_s, "video_bytes": info.size_bytes,
            "per_frame_ms": parts}


def limits(r: dict[str, Any]) -> str:
    """What bounds the frame rate, in words, from a bench() result."""
    words = []
    for name, label in (("one_mesh", "one mesh"), ("parts", "previous, one node per part")):
        ms = r["per_frame_ms"][name]
        total = ms["pose_ms"] + ms["render_ms"] + ms["overlay_ms"]
        fixed = min(ms["empty_scene_render_ms"], ms["render_ms"])
        draws = ms["render_ms"] - fixed
        aa = f"{ms['samples']}× multisample resolve" if ms["samples"] else "no multisampling"
        words.append(f"{label}: a frame takes {total:.1f} ms — the render call "
                     f"{ms['render_ms']:.1f} ms ({fixed:.1f} ms the fixed cost of any frame: "
                     f"clear, {aa}, colour read back; {draws:.1f} ms for "
                     f"{ms['draw_calls']} draw calls), posing {ms['pose_ms']:.1f} ms, overlay "
                     f"{ms['overlay_ms']:.1f} ms")
    return ("; ".join(words) + f". Encoding (libx264 veryfast, {r['encode_fps']:.0f} frames/s "
            "alone) runs in ffmpeg's own process beside the rendering: with encoding the two "
            "share the CPU cores, and so does llvmpipe's rasteriser with every other load.")
