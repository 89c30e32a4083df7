"""A long session as overlapping windows for the rollout (bounded memory).

The rollout simulates frames [start, stop) of each window in turn, one humanoid and one
controller state throughout; a window's reference (and the contact plan and balanced
centre-of-mass path built from it) covers [lo, hi), `margin` frames more on each side where
the session has them. The plan's filters, stance runs and path solve reach a few seconds
around a frame, so away from a reference's ends a window's plan is the whole session's to
float precision; the margin before also holds the frames a fall recovery rewrites (the last
second). Only one window's per-frame arrays are held at a time.
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass

import numpy as np

from services.body.skeleton import KEY_JOINTS, Skeleton
from services.dynamics.reference import Reference
from services.kinematics.infer import StreamedEstimate
from services.sensors.odometry import positions

WINDOW_FRAMES = 3600  # a minute at 60 Hz simulated per window
MARGIN_FRAMES = 600  # 10 s of reference on each side of it
ROOT_KEY = KEY_JOINTS.index(0)


@dataclass(frozen=True)
class Span:
    """Frames of one window: its reference [lo, hi), the frames it simulates [start, stop)."""

    lo: int
    start: int
    stop: int
    hi: int


@dataclass(frozen=True)
class Window:
    """One window's span and its reference (frame i of `ref` is frame span.lo + i)."""

    span: Span
    ref: Reference

    def local(self, frames: slice) -> slice:
        """The session frames `frames` as indices into `ref`."""
        return slice(frames.start - self.span.lo, frames.stop - self.span.lo)


def spans(num_frames: int, window: int = WINDOW_FRAMES, margin: int = MARGIN_FRAMES
          ) -> list[Span]:
    """Windows of `window` frames over `num_frames` (the last one absorbs a remainder shorter
    than `margin`, so no window is short), each reference `margin` wider on both sides."""
    if num_frames < 2 or window < 1 or margin < 0:
        raise ValueError(f"num_frames={num_frames}, window={window}, margin={margin}: need "
                         "at least 2 frames, a positive window and a margin >= 0")
    edges = list(range(0, num_frames, window)) + [num_frames]
    if len(edges) > 2 and edges[-1] - edges[-2] < margin:
        del edges[-2]
    return [Span(max(0, a - margin), a, b, min(num_frames, b + margin))
            for a, b in zip(edges[:-1], edges[1:], strict=True)]


def reference_windows(ref: Reference, layout: list[Span]) -> Iterator[Window]:
    """Windows of a whole reference (one window spanning it is the reference itself)."""
    T = ref.num_frames
    for s in layout:
        if (s.lo, s.hi) == (0, T):
            yield Window(s, ref)
            continue
        k = slice(s.lo, s.hi)
        ins = [None if a is None else a[k]
               for a in (ref.insole_grf, ref.insole_cop, ref.insole_contact)]
        truth = None
        if ref.truth is not None:
            tr = ref.truth
            truth = type(tr)(tr.root_pos[k], tr.local_quat[k], tr.joint_pos[k], tr.contact[k])
        yield Window(s, Reference(
            fps=ref.fps, height_m=ref.height_m, mass_kg=ref.mass_kg,
            joint_rel=ref.joint_rel[k], global_quat=ref.global_quat[k],
            local_quat=ref.local_quat[k], key_vel=ref.key_vel[k], sensors=ref.sensors[k],
            insole_grf=ins[0], insole_cop=ins[1], insole_contact=ins[2], truth=truth,
            name=ref.name, root_start=ref.est_root_pos[s.lo]))


def session_windows(est: StreamedEstimate, session, layout: list[Span]) -> Iterator[Window]:
    """Windows of the reference `Reference.from_estimate` of the whole estimate would be
    (without truth), built one at a time."""
    start = np.array([0.0, 0.0, Skeleton(session.meta.subject.height_m).rest_root_height])
    path = start + positions(est.key_vel[:, ROOT_KEY], est.fps)  # the whole est_root_pos
    for s in layout:
        k = slice(s.lo, s.hi)
        yield Window(s, Reference.from_estimate(est.frames(k), session, with_truth=False,
                                                frames=k, root_start=path[s.lo]))
