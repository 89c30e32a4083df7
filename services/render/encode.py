"""H.264 MP4 (yuv420p, moov atom first for streaming) through imageio-ffmpeg's bundled
ffmpeg, written beside the target and renamed into place only when complete; and what a
written MP4 holds, read back with the same ffmpeg."""

from __future__ import annotations

import contextlib
import os
import re
import subprocess
import tempfile
from collections.abc import Generator
from dataclasses import dataclass
from pathlib import Path
from types import TracebackType
from typing import Any

import imageio_ffmpeg
import numpy as np

PRESET = "veryfast"
CRF = 23


class Mp4Writer:
    """`with Mp4Writer(path, w, h, fps) as video: video.write(rgb)`; the file appears at `path`
    only when the block completes."""

    def __init__(self, path: Path, width: int, height: int, fps: float, *, crf: int = CRF,
                 preset: str = PRESET, threads: int = 0) -> None:
        if width % 2 or height % 2:
            raise ValueError(f"{width}×{height}: yuv420p needs even width and height")
        self.path = Path(path)
        self.size = (int(width), int(height))
        self.fps = float(fps)
        self.params = ["-preset", preset, "-crf", str(crf), "-movflags", "+faststart",
                       "-threads", str(threads), "-f", "mp4"]
        self.frames = 0
        self._tmp: Path | None = None
        self._gen: Generator[Any, Any, None] | None = None

    def __enter__(self) -> Mp4Writer:
        self.path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(dir=self.path.parent, prefix=f".{self.path.name}.",
                                   suffix=".mp4")
        os.close(fd)
        self._tmp = Path(tmp)
        self._gen = imageio_ffmpeg.write_frames(
            str(self._tmp), self.size, fps=self.fps, codec="libx264", pix_fmt_in="rgb24",
            pix_fmt_out="yuv420p", quality=None, macro_block_size=1,
            ffmpeg_log_level="error", output_params=self.params)
        self._gen.send(None)
        return self

    def write(self, frame: np.ndarray) -> None:
        w, h = self.size
        if frame.shape != (h, w, 3) or frame.dtype != np.uint8:
            raise ValueError(f"frame {frame.shape} {frame.dtype}; expected ({h}, {w}, 3) uint8")
        assert self._gen is not None, "write() outside the with block"
        self._gen.send(np.ascontiguousarray(frame))
        self.frames += 1

    def __exit__(self, kind: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        assert self._gen is not None and self._tmp is not None
        try:
            self._gen.close()  # waits for ffmpeg to finish the file
            if kind is None:
                if self.frames == 0:
                    raise ValueError("no frames were written")
                os.replace(self._tmp, self.path)
        finally:
            with contextlib.suppress(FileNotFoundError):
                self._tmp.unlink()


@dataclass(frozen=True)
class VideoProbe:
    """What ffmpeg reads from an MP4."""

    codec: str
    pix_fmt: str
    width: int
    height: int
    fps: float
    frames: int
    duration_s: float
    faststart: bool  # the moov atom comes before mdat


def _top_atoms(path: Path) -> list[str]:
    """The MP4's top-level box types, in file order."""
    out, pos, size = [], 0, path.stat().st_size
    with open(path, "rb") as f:
        while pos + 8 <= size:
            f.seek(pos)
            head = f.read(16)
            n, kind = int.from_bytes(head[:4], "big"), head[4:8].decode("latin-1")
            if n == 1:
                n = int.from_bytes(head[8:16], "big")
            elif n == 0:
                n = size - pos
            if n < 8:
                raise ValueError(f"{path}: corrupt MP4 box {kind!r} at byte {pos}")
            out.append(kind)
            pos += n
    return out


def probe(path: Path) -> VideoProbe:
    """Codec, pixel format, size, rate and exact frame count of a video file."""
    path = Path(path)
    if not path.is_file():
        raise ValueError(f"{path}: no such file")
    exe = imageio_ffmpeg.get_ffmpeg_exe()
    info = subprocess.run([exe, "-hide_banner", "-i", str(path)], capture_output=True,
                          text=True).stderr
    m = re.search(r"Stream #\S+(?:\[\w+\])?(?:\(\w+\))?: Video: (\w+)[^,]*, (\w+)[^,]*"
                  r"(?:\([^)]*\))?, (\d+)x(\d+)", info)
    if m is None:
        raise ValueError(f"{path}: no video stream ({info.strip().splitlines()[-1]})")
    fps = re.search(r"([\d.]+) fps", info)
    frames, secs = imageio_ffmpeg.count_frames_and_secs(str(path))
    atoms = _top_atoms(path)
    fast = "moov" in atoms and "mdat" in atoms and atoms.index("moov") < atoms.index("mdat")
    return VideoProbe(codec=m.group(1), pix_fmt=m.group(2), width=int(m.group(3)),
                      height=int(m.group(4)), fps=float(fps.group(1)) if fps else 0.0,
                      frames=int(frames), duration_s=float(secs), faststart=fast)
