"""`TrackingEnv`, the training episode on top of the physics layer (services.dynamics.env):
reference-state init, the PHC imitation reward and power penalty (services.dynamics.rewards),
termination, and the gym-like `reset() / step(action)` that `vec_env` runs; `amp_features`
for the trainer and `step_rate`, the control steps per second."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from services.body import humanoid as hum
from services.dynamics.env import (
    CONTROL_HZ,
    OBS_DIM,
    PHYSICS_HZ,
    BaseControl,
    HumanoidEnv,
    StepResult,
)
from services.dynamics.reference import Reference
from services.dynamics.rewards import (
    FALL_DISTANCE_M,
    FALL_ROOT_HEIGHT_M,
    IMITATION_WEIGHTS,
    POWER_WEIGHT,
    ROOT_VEL_WEIGHTS,
    has_fallen,
    imitation_errors,
    imitation_reward,
    power,
)
from services.dynamics.terrain import Terrain

AMP_KEYS = ("root_pos", "root_quat", "root_lin_vel", "root_ang_vel", "hinge_pos", "hinge_vel",
            "body_pos")


def amp_features(info: dict[str, np.ndarray]) -> np.ndarray:
    """AMP features (N, amp.FRAME_DIM) from a batch of TrackingEnv infos (the amp_* arrays).

    The AMP inputs travel raw and are featurised here in one batched call, far cheaper than
    once per environment step in the workers.
    """
    from services.dynamics.amp import frame_features

    return frame_features(**{k: info[f"amp_{k}"] for k in AMP_KEYS})


@dataclass(frozen=True)
class TrackingConfig:
    """Episode settings of TrackingEnv."""

    episode_frames: int = 300  # longest episode, control steps
    random_start: bool = True  # reference-state init at a random frame (else frame 0)
    angle_noise: float = 0.0  # RSI perturbation of hinge angles, rad (std)
    vel_noise: float = 0.0  # RSI perturbation of qvel (std)
    fall_distance: float = FALL_DISTANCE_M
    min_root_height: float = FALL_ROOT_HEIGHT_M
    power_weight: float = POWER_WEIGHT
    # the base the residual acts around (base_targets): balance feedforward, no velocity lead
    control: BaseControl = BaseControl(velocity_lead=False)
    # imitation positions and the body-distance termination ignore the horizontal drift from
    # the truth (imitation_errors, has_fallen)
    anchor_xy: bool = False
    root_vel_reward: bool = False  # imitation_reward with ROOT_VEL_WEIGHTS

    def __post_init__(self) -> None:
        if self.episode_frames < 1:
            raise ValueError(f"episode_frames={self.episode_frames} must be >= 1")


class TrackingEnv:
    """Training episodes tracking references with truth (gym-like; one env per process slot).

    reset() → obs; step(action) → (obs, reward, terminated, truncated, info). The action is
    the residual (69,) rad added to the base targets of the frame being reached
    (`HumanoidEnv.base_targets` with `config.control`; ActorCritic.residual gives it).
    reward = PHC imitation reward − power_weight · power; the AMP reward is the trainer's
    (from `amp_features(info)`). info holds per step: imitation, power, reward_task, frame,
    ref (index) and the amp_* inputs of the new state.
    Terminated on a fall (`has_fallen` against the truth); truncated at the reference's end or
    after `config.episode_frames` steps. References of several subjects get one HumanoidEnv
    per subject.
    """

    obs_dim = OBS_DIM
    act_dim = hum.NUM_HINGES

    def __init__(self, refs: Sequence[Reference], *, seed: int = 0,
                 terrain: Terrain | None = None, physics_hz: int = PHYSICS_HZ,
                 control_hz: int = CONTROL_HZ, config: TrackingConfig | None = None) -> None:
        check_references(refs, "TrackingEnv")
        self.refs = list(refs)
        self.config = config or TrackingConfig()
        self.rng = np.random.default_rng(seed)
        self._terrain = terrain
        self._hz = (physics_hz, control_hz)
        self._envs: dict[tuple[float, float], HumanoidEnv] = {}
        self.env: HumanoidEnv | None = None
        self.ref_index = 0
        self.frame = 0
        self.steps = 0

    def _env_for(self, ref: Reference) -> HumanoidEnv:
        key = (ref.height_m, ref.mass_kg)
        if key not in self._envs:
            self._envs[key] = HumanoidEnv(ref.height_m, ref.mass_kg, self._terrain, *self._hz)
        return self._envs[key]

    @property
    def ref(self) -> Reference:
        return self.refs[self.ref_index]

    def reset(self, ref_index: int | None = None, frame: int | None = None) -> np.ndarray:
        """Start an episode (random reference and start frame unless given); its first obs."""
        cfg = self.config
        self.ref_index, frame = choose_start(self.rng, self.refs, cfg, ref_index, frame)
        ref = self.ref
        self.env = self._env_for(ref)
        self.env.reset(ref, frame, angle_noise=cfg.angle_noise, vel_noise=cfg.vel_noise,
                       rng=self.rng)
        self.frame, self.steps = frame, 0
        return self.env.observation(ref, frame + 1)

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict]:
        """One control step with residual `action` (69,) rad."""
        if self.env is None:
            raise RuntimeError("call reset() before step()")
        action = np.asarray(action, dtype=np.float64)
        if action.shape != (self.act_dim,):
            raise ValueError(f"action has shape {action.shape}; expected ({self.act_dim},) "
                             "hinge target residuals in rad")
        ref, env, cfg = self.ref, self.env, self.config
        t = self.frame + 1
        res = env.step(env.base_targets(ref, t, cfg.control) + action)
        self.frame, self.steps = t, self.steps + 1
        return score_step(env, ref, self.ref_index, t, self.steps, res, cfg)


def check_references(refs: Sequence[Reference], owner: str) -> None:
    """Raise unless `refs` is a non-empty list of references with truth and a step each."""
    if not refs:
        raise ValueError(f"{owner} needs at least one reference")
    for r in refs:
        if r.truth is None:
            raise ValueError(f"reference {r.name!r} has no truth; training needs it")
        if r.num_frames < 2:
            raise ValueError(f"reference {r.name!r} is shorter than 2 frames")


def choose_start(rng: np.random.Generator, refs: Sequence[Reference], cfg: TrackingConfig,
                 ref_index: int | None, frame: int | None) -> tuple[int, int]:
    """An episode's (reference index, start frame): random unless given (frame 0 unless
    cfg.random_start), with at least one step left."""
    index = int(rng.integers(len(refs))) if ref_index is None else int(ref_index)
    n = refs[index].num_frames
    if frame is None:
        frame = int(rng.integers(n - 1)) if cfg.random_start else 0
    if not 0 <= frame < n - 1:
        raise ValueError(f"start frame {frame} leaves no step in {n} frames")
    return index, frame


def score_step(env: HumanoidEnv, ref: Reference, ref_index: int, t: int, steps: int,
               res: StepResult, cfg: TrackingConfig
               ) -> tuple[np.ndarray, float, bool, bool, dict]:
    """A training step's (obs, reward, terminated, truncated, info) once the humanoid has
    reached frame t of reference `ref_index` on the episode's `steps`-th step: reward =
    imitation − power_weight · power, terminated on a fall or divergence, truncated at the
    reference's end or after cfg.episode_frames; info as the class docstring says."""
    sim = res.state
    truth = ref.truth_frame(t)
    err = imitation_errors(sim, truth, cfg.anchor_xy)
    imit = imitation_reward(err, ROOT_VEL_WEIGHTS if cfg.root_vel_reward else IMITATION_WEIGHTS)
    pw = power(sim)
    reward = imit - cfg.power_weight * pw
    terminated = res.unstable or has_fallen(sim, truth.body_pos, max_distance=cfg.fall_distance,
                                            min_root_height=cfg.min_root_height,
                                            anchor_xy=cfg.anchor_xy)
    truncated = not terminated and (t >= ref.num_frames - 1 or steps >= cfg.episode_frames)
    obs = env.observation(ref, min(t + 1, ref.num_frames - 1))
    if res.unstable:  # a diverged state must not reach the trainer's buffers
        np.nan_to_num(obs, copy=False, nan=0.0, posinf=0.0, neginf=0.0)
    info: dict = {"imitation": imit, "power": pw, "reward_task": reward, "frame": t,
                  "ref": ref_index, "unstable": res.unstable}
    info.update({f"amp_{k}": v for k, v in sim.amp_inputs().items()})
    return obs, (0.0 if res.unstable else reward), terminated, truncated, info


def make_tracking_env(index: int, refs: Sequence[Reference], seed: int = 0,
                      **kwargs: object) -> TrackingEnv:
    """TrackingEnv number `index` of a batch, seeded seed + index (a picklable VecEnv factory
    through functools.partial(make_tracking_env, refs=..., seed=..., config=...))."""
    return TrackingEnv(refs, seed=seed + index, **kwargs)  # type: ignore[arg-type]


def step_rate(steps: int = 600, physics_hz: int = PHYSICS_HZ,
              control_hz: int = CONTROL_HZ) -> dict[str, float]:
    """Control steps per second on this core, standing on flat ground: `step` alone (PD
    targets held), and a full TrackingEnv step (step, observation, reward, termination)."""
    import time

    from services.dynamics.reference import standing_reference

    if steps < 1:
        raise ValueError(f"steps={steps} must be >= 1")
    ref = standing_reference(seconds=max(2.0, (steps + 2) / control_hz), fps=control_hz)
    env = HumanoidEnv(ref.height_m, ref.mass_kg, physics_hz=physics_hz, control_hz=control_hz)
    env.reset(ref, 0)
    target = ref.targets[0]
    t0 = time.perf_counter()
    for _ in range(steps):
        env.step(target)
    step_only = steps / (time.perf_counter() - t0)
    task = TrackingEnv([ref], physics_hz=physics_hz, control_hz=control_hz,
                       config=TrackingConfig(episode_frames=steps, random_start=False))
    task.reset()
    zero = np.zeros(task.act_dim)
    t0 = time.perf_counter()
    for _ in range(steps):
        *_, terminated, truncated, _ = task.step(zero)
        if terminated or truncated:
            task.reset()
    return {"step_per_s": step_only, "tracking_step_per_s": steps / (time.perf_counter() - t0)}
