"""pyrender on EGL (Mesa llvmpipe on the CPU), imported and created lazily, one renderer per
process.

EGL does not survive fork: a child forked from a process that had created a GL context hangs
when it renders. So nothing here runs at import time: the renderer is made on first use inside
the process that renders (a Celery pool child, never its parent); a forked child forgets the
renderer it inherited without touching it, and refuses to render (a clear error, not a hang).
"""

from __future__ import annotations

import functools
import os
import threading
from types import ModuleType
from typing import Any

_lock = threading.Lock()
# (pid, w, h, slot, samples) → OffscreenRenderer
_renderers: dict[tuple[int, int, int, int, int], Any] = {}
PYRENDER_SAMPLES = 4  # the multisampling pyrender's main framebuffer is made with
_inherited: list[Any] = []  # renderers a forked child got from its parent: never freed there

INSTALL_HINT = ("offscreen rendering needs EGL with Mesa: install the Debian packages libegl1 "
                "libegl-mesa0 libgl1-mesa-dri (scripts/install.sh does when run as root)")


class RenderUnavailable(RuntimeError):  # noqa: N818 (the name says what happened)
    """No OpenGL context could be created for offscreen rendering."""


def pyrender_module() -> ModuleType:
    """pyrender, imported for EGL (PYOPENGL_PLATFORM=egl unless set otherwise)."""
    os.environ.setdefault("PYOPENGL_PLATFORM", "egl")
    import numpy as np

    if not hasattr(np, "infty"):  # numpy 2 removed the alias pyrender still uses
        np.infty = np.inf
    try:
        import pyrender
    except ImportError as e:  # PyOpenGL raises ImportError when libEGL is missing
        raise RenderUnavailable(f"{INSTALL_HINT} ({e})") from e
    return pyrender


def _forget_after_fork() -> None:
    """In a forked child: drop the parent's renderers without freeing their GL state, and
    remember that this process cannot render."""
    global _lock
    _lock = threading.Lock()  # the parent may have held it while forking
    for r in _renderers.values():
        r.delete = _noop  # OffscreenRenderer.__del__ calls delete()
        inner = getattr(r, "_renderer", None)
        if inner is not None:
            inner.delete = _noop
        _inherited.append(r)
    _renderers.clear()


def _noop() -> None:
    return None


os.register_at_fork(after_in_child=_forget_after_fork)


def _read_colour_only(self: Any, samples: int, scene: Any, flags: Any) -> tuple[Any, None]:
    """pyrender's framebuffer read without the depth buffer (the preview needs colour only):
    resolve the multisampled colour buffer (when `samples` > 0), read it back as RGB, flip it
    upright (a view: copying it is a memcpy, where dropping an RGBA read's alpha costs a
    strided copy of 2.4 ms a frame). Replaces Renderer._read_main_framebuffer
    of pyrender 0.1.45 (pinned) on our renderers."""
    import numpy as np
    from OpenGL import GL

    w, h = self._main_fb_dims
    GL.glBindFramebuffer(GL.GL_READ_FRAMEBUFFER, self._main_fb_ms)
    if samples:
        GL.glBindFramebuffer(GL.GL_DRAW_FRAMEBUFFER, self._main_fb)
        GL.glBlitFramebuffer(0, 0, w, h, 0, 0, w, h, GL.GL_COLOR_BUFFER_BIT, GL.GL_LINEAR)
        GL.glBindFramebuffer(GL.GL_READ_FRAMEBUFFER, self._main_fb)
    buf = GL.glReadPixels(0, 0, w, h, GL.GL_RGB, GL.GL_UNSIGNED_BYTE)
    return np.frombuffer(buf, np.uint8).reshape(h, w, 3)[::-1], None


def _configure(r: Any, samples: int) -> None:
    """Give the framebuffer pyrender draws into `samples` samples per pixel (0: none), and
    smooth lines: without multisampling a line's coverage becomes its alpha, which a blended
    material (the floor grid's) mixes in; with multisampling GL ignores it."""
    from OpenGL import GL

    inner = r._renderer
    r._platform.make_current()
    GL.glEnable(GL.GL_LINE_SMOOTH)
    GL.glHint(GL.GL_LINE_SMOOTH_HINT, GL.GL_NICEST)
    if samples == PYRENDER_SAMPLES:
        return
    inner._configure_main_framebuffer()  # made on the first render otherwise
    w, h = inner._main_fb_dims
    for buffer, fmt in ((inner._main_cb_ms, GL.GL_RGBA),
                        (inner._main_db_ms, GL.GL_DEPTH_COMPONENT24)):
        GL.glBindRenderbuffer(GL.GL_RENDERBUFFER, buffer)
        GL.glRenderbufferStorageMultisample(GL.GL_RENDERBUFFER, samples, fmt, w, h)
    GL.glBindRenderbuffer(GL.GL_RENDERBUFFER, 0)


def offscreen_renderer(width: int, height: int, slot: int = 0,
                       samples: int = PYRENDER_SAMPLES) -> Any:
    """This process's pyrender.OffscreenRenderer of `width`×`height` drawing with `samples`
    samples per pixel (0: no multisampling), created on first use (another `slot`: another
    renderer of that size, with its own context and meshes).

    Its render() returns (colour, None): the depth buffer is not read back (a quarter of the
    frame time on llvmpipe)."""
    if samples not in (0, 2, 4, 8):
        raise ValueError(f"samples={samples}: must be 0 (no multisampling), 2, 4 or 8")
    key = (os.getpid(), int(width), int(height), int(slot), int(samples))
    with _lock:
        r = _renderers.get(key)
        if r is None:
            if _inherited:
                raise RenderUnavailable(
                    "this process was forked from one that had already rendered (an OpenGL "
                    "context does not survive fork: rendering here would hang); render in a "
                    "process whose parent never rendered")
            pyrender = pyrender_module()
            try:
                r = pyrender.OffscreenRenderer(width, height)
            except Exception as e:  # EGL/GL errors come in several PyOpenGL types
                raise RenderUnavailable(f"no EGL context could be created ({type(e).__name__}: "
                                        f"{e}); {INSTALL_HINT}") from e
            inner = r._renderer
            inner._read_main_framebuffer = functools.partial(_read_colour_only, inner, samples)
            _configure(r, samples)
            _renderers[key] = r
        return r


def gl_renderer_name(width: int = 64, height: int = 64) -> str:
    """The OpenGL renderer string of this process's context (e.g. 'llvmpipe (LLVM 15…)')."""
    r = offscreen_renderer(width, height)
    r._platform.make_current()  # the name needs a current context
    try:
        from OpenGL import GL

        raw = GL.glGetString(GL.GL_RENDERER)
    finally:
        r._platform.make_uncurrent()
    return raw.decode() if isinstance(raw, bytes) else str(raw)
