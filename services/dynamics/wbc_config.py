"""The whole-body controller's settings: task weights and gains, its solve statistics, and
the residual DynamicsNet adds to its task targets (the action layout of the QP base)."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from services.body import humanoid as hum

# Bumped whenever the QP base's behaviour changes (gains, plan, footholds, the residual's
# bounds): a training checkpoint made on another version of the base refuses to resume.
QP_BASE_VERSION = 2

# the residual DynamicsNet adds to the QP's task targets (`WbcResidual.from_action`)
ACTION_LAYOUT: tuple[tuple[str, int], ...] = (("root", 3), ("landing", 4),
                                              ("posture", hum.NUM_HINGES))
ACTION_DIM = sum(n for _, n in ACTION_LAYOUT)


@dataclass(frozen=True)
class WbcGains:
    """Task weights and PD gains (1/s², 1/s)."""

    w_root: float = 100.0
    root_kp: float = 100.0
    root_kd: float = 20.0
    w_ori: float = 10.0
    ori_kp: float = 100.0
    ori_kd: float = 20.0
    w_posture: float = 1.0
    posture_kp: float = 225.0
    posture_kd: float = 30.0
    w_swing: float = 100.0
    swing_kp: float = 400.0
    swing_kd: float = 40.0
    stance_kp: float = 400.0
    stance_kd: float = 40.0
    flat_kp: float = 100.0
    flat_kd: float = 20.0
    w_flat: float = 100.0  # a stance foot on an edge rolling onto its sole
    w_com: float = 1000.0
    com_kp: float = 50.0
    com_kd: float = 15.0
    w_angmom: float = 1.0
    angmom_kd: float = 10.0
    balance_path: bool = True  # track com_path.feasible_com, not the estimate's own
    capture_gain: float = 1.0  # share of the capture-point error the landing moves by
    w_reg: float = 1e-4
    w_force: float = 1e-3


@dataclass
class WbcStats:
    """Solves and PD fallbacks of one controller."""

    solves: int = 0
    fallbacks: int = 0
    solve_s: float = 0.0

    @property
    def fallbacks_per_1000(self) -> float:
        return 1000.0 * self.fallbacks / max(1, self.solves)


@dataclass(frozen=True)
class WbcResidual:
    """DynamicsNet's residual on the task targets: root offset (3, m), swing landing offset
    per foot (2 × 2, m, horizontal), posture offsets (69, rad)."""

    root: np.ndarray = field(default_factory=lambda: np.zeros(3))
    landing: np.ndarray = field(default_factory=lambda: np.zeros((2, 2)))
    posture: np.ndarray = field(default_factory=lambda: np.zeros(hum.NUM_HINGES))

    @classmethod
    def from_action(cls, action: np.ndarray) -> WbcResidual:
        a = np.asarray(action, dtype=np.float64)
        if a.shape != (ACTION_DIM,):
            raise ValueError(f"action has shape {a.shape}; expected ({ACTION_DIM},)")
        return cls(a[0:3], a[3:7].reshape(2, 2), a[7:])


ZERO_RESIDUAL = WbcResidual()
