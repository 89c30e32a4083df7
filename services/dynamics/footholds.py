"""Where the simulated feet actually stand, against where the plan put them.

The plan (contact_plan.py) pins each stance foot and balances its centre-of-mass path over
those pins (com_path.py). The simulated humanoid starts from the estimate's first pose and
lands its swings a few centimetres off the plan, so its real support polygon is not the
planned one; tracking the planned CoM over the real feet then walks the CoM off the sole.

`Footholds` keeps, per foot, the offset of its real foothold from the plan's pin of that
stance run (set when the foot settles flat, held while it stands). The centre-of-mass and root
targets move by the stance feet's offsets, weighted by where the planned CoM sits between the
planned pins, so the plan's CoM-over-support relation holds on the real feet. A swing foot's
target moves from its lift-off offset to its landing offset: the stance foot's offset, less
the share RETURN_GAIN, so the step is taken relative to the real stance foot and the path
returns to the plan's over a few steps instead of drifting.
"""

from __future__ import annotations

import numpy as np

from services.dynamics.contact_plan import ContactPlan
from services.motion.signals import smoothstep

RETURN_GAIN = 0.3  # share of the stance foot's offset a landing does not carry over
SMOOTH_S = 0.1  # time constant of the CoM/root shift, s (a touchdown moves it in steps)


def next_pins(plan: ContactPlan, backwards: bool = False) -> np.ndarray:
    """Per frame and foot (T, 2, 2) the plan's pin of the stance run at or after the frame
    (`backwards`: at or before it); where there is none, the frame's own target."""
    T = plan.num_frames
    pins = plan.foot_pos[:, :, :2].copy()
    frames = range(T) if backwards else range(T - 1, -1, -1)
    for side in (0, 1):
        st = plan.stance[:, side]
        pin = None
        for t in frames:
            if st[t]:
                pin = plan.foot_pos[t, side, :2]
            if pin is not None:
                pins[t, side] = pin
    return pins


class Footholds:
    """Per-foot offsets (real − planned foothold) and the shifts they give the targets."""

    def __init__(self, control_dt: float) -> None:
        self._alpha = min(1.0, control_dt / SMOOTH_S)
        self._plan: ContactPlan | None = None
        self._pins = np.zeros((0, 2, 2))
        self._last_pins = np.zeros((0, 2, 2))
        self.settled_at = np.zeros((2, 2))  # per foot, where it last settled flat
        self.reset()

    def reset(self) -> None:
        """Forget the offsets (after the humanoid is put somewhere new)."""
        self.offset = np.zeros((2, 2))  # per foot, of its current or last stance
        self._lift = np.zeros((2, 2))  # per foot, its offset when it lifted off
        self._was_stance = [False, False]
        self.shift = np.zeros(2)  # of the CoM and root targets, smoothed
        self._shift_target = np.zeros(2)

    def start_at(self, shift: np.ndarray) -> None:
        """After a reset: the whole body is `shift` (2,) off the plan; so is each foot."""
        self.shift = np.array(shift, dtype=np.float64)
        self._shift_target = self.shift.copy()
        self.offset[:] = self.shift
        self._lift[:] = self.shift

    def prepare(self, plan: ContactPlan) -> None:
        """The plan the offsets are measured against (its pins per frame)."""
        self._plan = plan
        self._pins = next_pins(plan)
        self._last_pins = next_pins(plan, backwards=True)

    def settled(self, plan: ContactPlan, t: int, side: int, foot_xy: np.ndarray) -> None:
        """Foot `side` settled flat at foot_xy (2,) on frame t: its offset from the plan's pin
        of that stance run (for a foot held down past its planned lift-off, the run it
        belongs to, not the next one)."""
        if self._plan is not plan:
            self.prepare(plan)
        self.settled_at[side] = foot_xy
        pins = self._pins if plan.stance[t, side] else self._last_pins
        self.offset[side] = foot_xy - pins[t, side]

    def update(self, plan: ContactPlan, t: int, stance: list[int], com_plan: np.ndarray
               ) -> None:
        """Advance the CoM/root shift one control step for the stance feet of frame t."""
        if self._plan is not plan:
            self.prepare(plan)
        for side in (0, 1):
            standing = side in stance
            if self._was_stance[side] and not standing:
                self._lift[side] = self.offset[side]
            self._was_stance[side] = standing
        if len(stance) == 1:
            self._shift_target = self.offset[stance[0]].copy()
        elif len(stance) == 2:
            a, b = self._pins[t, 0], self._pins[t, 1]
            ab = b - a
            s = float(np.clip((com_plan[:2] - a) @ ab / max(ab @ ab, 1e-9), 0.0, 1.0))
            self._shift_target = (1.0 - s) * self.offset[0] + s * self.offset[1]
        self.shift = self.shift + self._alpha * (self._shift_target - self.shift)

    def swing_offset(self, plan: ContactPlan, t: int, side: int) -> np.ndarray:
        """Horizontal shift (2,) of a swing foot's target on frame t: from its lift-off offset
        to the landing offset (the other foot's, less RETURN_GAIN of it) over the swing."""
        # a foot the plan has already landed is aimed at its landing
        s = 1.0 if plan.stance[t, side] else float(smoothstep(np.array(plan.swing_phase[t, side])))
        land = (1.0 - RETURN_GAIN) * self.offset[1 - side]
        return (1.0 - s) * self._lift[side] + s * land
