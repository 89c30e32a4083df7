"""The training episode's reward and termination (services.dynamics.tracking): PHC-style
imitation errors and reward against the truth, the actuators' power, and the fall test."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from services.dynamics.reference import TruthFrame
from services.dynamics.state_difference import SimState

# PHC imitation reward (DESIGN §6): weight and sharpness per error term, power penalty weight.
IMITATION_WEIGHTS = {"pos": (0.5, 100.0), "rot": (0.3, 10.0), "vel": (0.1, 0.1),
                     "ang_vel": (0.1, 0.1)}
# With the drift-free positions (TrackingConfig.anchor_xy) nothing above rewards walking at the
# truth's speed (the velocity term's sharpness 0.1 is flat at walking-speed errors): a tenth of
# the weight moves from the positions to the pelvis's horizontal velocity (0.3 m/s off: 0.41).
ROOT_VEL_WEIGHTS = {**IMITATION_WEIGHTS, "pos": (0.4, 100.0), "root_vel": (0.1, 10.0)}
POWER_WEIGHT = 0.0005
FALL_DISTANCE_M = 0.5
FALL_ROOT_HEIGHT_M = 0.3


@dataclass(frozen=True)
class ImitationErrors:
    """Mean squared errors against the truth, over the 24 bodies: pos (m², mean over bodies
    and axes), rot (rad², squared geodesic angle of the global rotations), vel ((m/s)²) and
    ang_vel ((rad/s)²), both mean over bodies and axes (PHC's convention)."""

    pos: float
    rot: float
    vel: float
    ang_vel: float
    root_vel: float = 0.0  # (m/s)², the pelvis's horizontal velocity


def _anchor_offset(sim: SimState, truth_body_pos: np.ndarray, anchor_xy: bool) -> np.ndarray:
    """(3,) offset that moves the simulated root horizontally over the truth's root (zero
    unless anchor_xy)."""
    if not anchor_xy:
        return np.zeros(3)
    d = truth_body_pos[0] - sim.body_pos[0]
    return np.array([d[0], d[1], 0.0])


def imitation_errors(sim: SimState, truth: TruthFrame, anchor_xy: bool = False
                     ) -> ImitationErrors:
    """PHC-style tracking errors of the simulated state against the truth frame; with
    `anchor_xy` the positions are compared with the simulated root moved horizontally over
    the truth's (the horizontal drift from the truth, which the policy cannot observe, then
    costs nothing; velocities and rotations are compared as they are)."""
    dp = (sim.body_pos + _anchor_offset(sim, truth.body_pos, anchor_xy)
          - truth.body_pos).ravel()
    dv = (sim.body_lin_vel - truth.body_lin_vel).ravel()
    dw = (sim.body_ang_vel - truth.body_ang_vel).ravel()
    # Geodesic angle of R = R_simᵀ R_truth: atan2(|skew part| , (trace − 1) / 2), exact near 0.
    R = sim.body_mat.transpose(0, 2, 1) @ truth.body_mat
    skew = R - R.transpose(0, 2, 1)  # its Frobenius norm is 2√2 sin θ
    sin = np.sqrt(np.einsum("bij,bij->b", skew, skew) * 0.125)
    angle = np.arctan2(sin, 0.5 * (np.einsum("bii->b", R) - 1.0))
    n = dp.size
    dr = dv[:2]  # the root is body 0
    return ImitationErrors(pos=float(dp @ dp) / n, rot=float(angle @ angle) / angle.size,
                           vel=float(dv @ dv) / n, ang_vel=float(dw @ dw) / n,
                           root_vel=float(dr @ dr))


def imitation_reward(err: ImitationErrors,
                     weights: dict[str, tuple[float, float]] = IMITATION_WEIGHTS) -> float:
    """Σ w·exp(−k·error) over the terms of `weights` (name: (w, k)); by default PHC's
    0.5·exp(−100·pos) + 0.3·exp(−10·rot) + 0.1·exp(−0.1·vel) + 0.1·exp(−0.1·ang_vel)."""
    return float(sum(w * math.exp(-k * getattr(err, name)) for name, (w, k) in weights.items()))


def power(sim: SimState) -> float:
    """Mechanical power of the actuators Σ|τ·q̇| (W)."""
    return float(np.abs(sim.torque * sim.hinge_vel).sum())


def has_fallen(sim: SimState, ref_body_pos: np.ndarray | None = None, *,
               max_distance: float = FALL_DISTANCE_M,
               min_root_height: float = FALL_ROOT_HEIGHT_M, anchor_xy: bool = False) -> bool:
    """Termination: the root is lower than `min_root_height` above the terrain, or any body is
    farther than `max_distance` from the reference body positions (24, 3) when given (with
    `anchor_xy`: after moving the simulated root horizontally over the reference's, so only
    the pose and the height count, not the horizontal drift)."""
    if sim.root_height < min_root_height:
        return True
    if ref_body_pos is None:
        return False
    d2 = ((sim.body_pos + _anchor_offset(sim, ref_body_pos, anchor_xy)
           - ref_body_pos) ** 2).sum(-1)
    return bool(d2.max() > max_distance * max_distance)


