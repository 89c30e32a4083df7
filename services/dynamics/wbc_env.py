"""Training episodes on the whole-body QP base: DynamicsNet's action is a bounded residual on
the QP's task targets (wbc_config.ACTION_LAYOUT), not on PD targets.

`WbcTrackingEnv` is `tracking.TrackingEnv` with the base swapped: a torque-actuated humanoid with
rigid soles, one `WholeBodyController` and `ContactPlan` per reference (built and prepared
once), stepped by `HumanoidEnv.step_wbc`. Observation, imitation reward, power penalty,
termination and the AMP inputs in `info` are TrackingEnv's (the same functions), so the
policy's observation and the trainer's loop are unchanged; only the action differs.

The action is normalised: each entry in [-1, 1] (clipped) times its bound in
`ResidualBounds`. A zero action is exactly the zero-residual base.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass
from functools import cached_property

import numpy as np

from services.dynamics.contact_plan import ContactPlan, build_plan
from services.dynamics.env import CONTROL_HZ, OBS_DIM, PHYSICS_HZ, HumanoidEnv
from services.dynamics.reference import Reference
from services.dynamics.terrain import Terrain
from services.dynamics.tracking import (
    TrackingConfig,
    check_references,
    choose_start,
    score_step,
)
from services.dynamics.wbc import WholeBodyController
from services.dynamics.wbc_config import ACTION_DIM, ACTION_LAYOUT, WbcResidual

# Residual bounds: the residual corrects the QP's targets, it does not replace its tasks.
# root: through the root task's PD (WbcGains.root_kp 100 /s²) 5 cm asks 5 m/s², half a g,
# a firm lean or weight shift; much more would fight the CoM task the root rides on.
ROOT_BOUND_M = 0.05
# landing: a third of the capture step's reach (wbc.CAPTURE_MAX_M 0.30 m), enough for the
# estimate's step length and width errors without the policy taking over foot placement.
LANDING_BOUND_M = 0.10
# posture: 8.6°, of the order of the QP base's joint-angle error against the truth (MPJRE,
# docs/dynamics_eval.md; several times the estimate's own): room to bend a hip or an ankle.
POSTURE_BOUND_RAD = 0.15
# an episode starts on the estimate's root velocity averaged over this long (one frame's is
# noisy), as rollout starts a session
START_VEL_AVERAGE_S = 0.25


@dataclass(frozen=True)
class ResidualBounds:
    """What a normalised action of ±1 means per block of ACTION_LAYOUT (m, m, rad)."""

    root: float = ROOT_BOUND_M
    landing: float = LANDING_BOUND_M
    posture: float = POSTURE_BOUND_RAD

    def __post_init__(self) -> None:
        for name, v in asdict(self).items():
            if not (np.isfinite(v) and v > 0.0):
                raise ValueError(f"residual bound {name}={v} must be a positive number")

    @cached_property
    def scale(self) -> np.ndarray:
        """(ACTION_DIM,) the bound of each action entry (read-only)."""
        per = asdict(self)
        out = np.concatenate([np.full(n, per[name]) for name, n in ACTION_LAYOUT])
        out.flags.writeable = False
        return out

    def residual(self, action: np.ndarray) -> WbcResidual:
        """The QP residual of a normalised action (ACTION_DIM,), clipped to [-1, 1]."""
        a = np.asarray(action, dtype=np.float64)
        if a.shape != (ACTION_DIM,):
            raise ValueError(f"action has shape {a.shape}; expected ({ACTION_DIM},) "
                             "normalised QP residuals")
        if not np.isfinite(a).all():
            raise ValueError("action contains NaN or infinite values")
        return WbcResidual.from_action(np.clip(a, -1.0, 1.0) * self.scale)

    def as_dict(self) -> dict[str, float]:
        return asdict(self)

    @classmethod
    def from_dict(cls, d: Mapping[str, float]) -> ResidualBounds:
        missing = sorted({"root", "landing", "posture"} - set(d))
        if missing:
            raise ValueError(f"residual bounds lack {', '.join(missing)}")
        return cls(float(d["root"]), float(d["landing"]), float(d["posture"]))


QP_BOUNDS = ResidualBounds()


def qp_start_state(ref: Reference, frame: int) -> tuple[np.ndarray, np.ndarray]:
    """(qpos, qvel) to put the QP base's humanoid at `frame`: the estimate's pose (the plan's
    frame, not a truth the reference carries), its root velocity averaged over the next
    START_VEL_AVERAGE_S; `HumanoidEnv.reset(..., on_floor=True)` stands it on the floor."""
    if not 0 <= frame < ref.num_frames:
        raise ValueError(f"frame {frame} is outside the reference's {ref.num_frames} frames")
    qvel = ref.est_qvel[frame].copy()
    n = max(1, int(START_VEL_AVERAGE_S * ref.fps))
    qvel[0:3] = ref.est_qvel[frame:frame + n, 0:3].mean(axis=0)
    return ref.est_qpos[frame].copy(), qvel


class WbcTrackingEnv:
    """Training episodes on the QP base (gym-like, as `tracking.TrackingEnv`).

    reset() → obs; step(action (ACTION_DIM,) normalised) → (obs, reward, terminated,
    truncated, info). Start: a random reference and frame (or frame 0 unless
    `config.random_start`), the estimate's state there (`qp_start_state`, perturbed by
    config.angle_noise / vel_noise), the controller re-anchored (`wbc.reset(plan, frame)`).
    Reward, termination and info are TrackingEnv's; info also holds `qp_fallback` (1 when
    this step's QP failed and PD + gravity compensation stood in).
    """

    obs_dim = OBS_DIM
    act_dim = ACTION_DIM

    def __init__(self, refs: Sequence[Reference], *, seed: int = 0,
                 terrain: Terrain | None = None, physics_hz: int = PHYSICS_HZ,
                 control_hz: int = CONTROL_HZ, config: TrackingConfig | None = None,
                 bounds: ResidualBounds = QP_BOUNDS) -> None:
        check_references(refs, "WbcTrackingEnv")
        for r in refs:
            if abs(r.fps - control_hz) > 1e-9:  # the plan's frames are the control steps
                raise ValueError(f"reference {r.name!r} is at {r.fps} fps; the QP base steps "
                                 f"at control_hz={control_hz}")
        self.refs = list(refs)
        self.config = config or TrackingConfig()
        self.bounds = bounds
        self.rng = np.random.default_rng(seed)
        self._terrain = terrain
        self._hz = (physics_hz, control_hz)
        self._envs: dict[tuple[float, float], HumanoidEnv] = {}
        self._controllers: dict[int, tuple[WholeBodyController, ContactPlan]] = {}
        self.env: HumanoidEnv | None = None
        self.wbc: WholeBodyController | None = None
        self.plan: ContactPlan | None = None
        self.ref_index = 0
        self.frame = 0
        self.steps = 0

    @property
    def ref(self) -> Reference:
        return self.refs[self.ref_index]

    def _base_for(self, index: int) -> tuple[HumanoidEnv, WholeBodyController, ContactPlan]:
        """The subject's humanoid, and the reference's controller and plan (made once)."""
        ref = self.refs[index]
        key = (ref.height_m, ref.mass_kg)
        if key not in self._envs:
            self._envs[key] = HumanoidEnv(ref.height_m, ref.mass_kg, self._terrain, *self._hz,
                                          actuation="motor", rigid_sole=True)
        env = self._envs[key]
        if index not in self._controllers:
            ctrl = WholeBodyController(env.model, env.data, env.spec,
                                       control_dt=env.control_dt)
            plan = build_plan(ref)
            ctrl.prepare(plan)
            self._controllers[index] = (ctrl, plan)
        return (env, *self._controllers[index])

    def reset(self, ref_index: int | None = None, frame: int | None = None) -> np.ndarray:
        """Start an episode (random reference and start frame unless given); its first obs."""
        cfg = self.config
        self.ref_index, frame = choose_start(self.rng, self.refs, cfg, ref_index, frame)
        ref = self.ref
        self.env, self.wbc, self.plan = self._base_for(self.ref_index)
        qpos, qvel = qp_start_state(ref, frame)
        self.env.reset(None, qpos=qpos, qvel=qvel, on_floor=True, angle_noise=cfg.angle_noise,
                       vel_noise=cfg.vel_noise, rng=self.rng)
        self.wbc.reset(self.plan, frame)
        self.frame, self.steps = frame, 0
        return self.env.observation(ref, frame + 1)

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict]:
        """One control step with the normalised residual `action` (ACTION_DIM,)."""
        if self.env is None or self.wbc is None or self.plan is None:
            raise RuntimeError("call reset() before step()")
        residual = self.bounds.residual(action)
        ref, env, wbc, plan, cfg = self.ref, self.env, self.wbc, self.plan, self.config
        t = self.frame + 1
        fallbacks = wbc.stats.fallbacks
        res = env.step_wbc(lambda: wbc.command(plan, t, residual))
        self.frame, self.steps = t, self.steps + 1
        obs, reward, terminated, truncated, info = score_step(env, ref, self.ref_index, t,
                                                              self.steps, res, cfg)
        info["qp_fallback"] = float(wbc.stats.fallbacks > fallbacks)
        return obs, reward, terminated, truncated, info


def make_wbc_env(index: int, refs: Sequence[Reference], seed: int = 0,
                 **kwargs: object) -> WbcTrackingEnv:
    """WbcTrackingEnv number `index` of a batch, seeded seed + index (a picklable VecEnv
    factory through functools.partial, as tracking.make_tracking_env)."""
    return WbcTrackingEnv(refs, seed=seed + index, **kwargs)  # type: ignore[arg-type]
