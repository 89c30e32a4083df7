"""What is drawn onto each rendered frame (Pillow): the time, a tint and a label on frames that
came from fall recovery, and a one-line legend. Only small patches are touched per frame."""

from __future__ import annotations

from functools import cache

import numpy as np
from PIL import Image, ImageDraw, ImageFont

RECOVERY_TINT = np.array([255, 110, 0], np.uint16)  # orange
RECOVERY_ALPHA = 64  # of 256
TEXT = (20, 24, 32)
PANEL = (255, 255, 255)
RECOVERY_PANEL = (200, 70, 0)
LEGEND = "yellow foot: contact   arrow: ground reaction force (1 m = body weight)"


@cache
def font(size: int) -> ImageFont.ImageFont | ImageFont.FreeTypeFont:
    return ImageFont.load_default(size=size)


def _patch(text: str, size: int, fg: tuple[int, int, int], bg: tuple[int, int, int]
           ) -> np.ndarray:
    """`text` on a solid panel with a small margin, as an RGB array."""
    f = font(size)
    left, top, right, bottom = f.getbbox(text)
    pad = max(3, size // 4)
    img = Image.new("RGB", (right - left + 2 * pad, bottom - top + 2 * pad), bg)
    ImageDraw.Draw(img).text((pad - left, pad - top), text, fill=fg, font=f)
    return np.asarray(img)


def _paste(frame: np.ndarray, patch: np.ndarray, x: int, y: int) -> None:
    h = min(patch.shape[0], frame.shape[0] - y)
    w = min(patch.shape[1], frame.shape[1] - x)
    if h > 0 and w > 0:
        frame[y:y + h, x:x + w] = patch[:h, :w]


class Overlay:
    """Draws onto frames of `width`×`height` (RGB uint8, in place)."""

    def __init__(self, width: int, height: int, total_s: float) -> None:
        self.width, self.height = width, height
        self.size = max(12, round(height / 22))
        self.total = f"{total_s:.1f}"
        self.legend = _patch(LEGEND, max(10, self.size - 4), TEXT, PANEL)
        self.recovery = _patch("fall recovery: kinematic estimate", self.size, (255, 255, 255),
                               RECOVERY_PANEL)
        self.margin = max(4, self.size // 2)
        self._tint = np.empty((height, width, 3), np.uint16)

    def apply(self, frame: np.ndarray, t: float, recovered: bool) -> None:
        if recovered:  # in place in one preallocated buffer: a third of the time of temporaries
            tint = self._tint
            np.multiply(frame, 256 - RECOVERY_ALPHA, out=tint, dtype=np.uint16)
            tint += RECOVERY_TINT * RECOVERY_ALPHA
            tint >>= 8
            frame[:] = tint
            _paste(frame, self.recovery, self.width - self.recovery.shape[1] - self.margin,
                   self.margin)
        _paste(frame, _patch(f"{t:6.2f} s / {self.total} s", self.size, TEXT, PANEL),
               self.margin, self.margin)
        _paste(frame, self.legend, self.margin,
               self.height - self.legend.shape[0] - self.margin)
