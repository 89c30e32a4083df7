"""Offscreen preview video of a RESULT: pyrender on EGL (Mesa llvmpipe, CPU), H.264 MP4.

`render_video(arrays, out, seconds)` draws the humanoid, a floor grid, per-foot GRF arrows,
foot-contact highlights, a tint on fall-recovery frames and a time overlay, seen by a camera
that follows the subject. The OpenGL renderer is created lazily, in the process that renders.
"""

from services.render.video import DEFAULT_SECONDS, FPS, HEIGHT, WIDTH, VideoInfo, render_video

__all__ = ["DEFAULT_SECONDS", "FPS", "HEIGHT", "WIDTH", "VideoInfo", "render_video"]
