"""Training of DynamicsNet: PPO + AMP over vectorised MuJoCo environments on the CPU.

The policy tracks the *frozen shipped KinematicsNet* run on noisy synthetic sensors; its
imitation reward compares the simulation with the truth, so it learns to correct estimation
errors. Reward = task_weight · (imitation − power penalty) + amp_weight · AMP reward.
Resumable: everything is checkpointed to `<out>.ckpt` every few minutes; a CSV log with
samples/s, returns, episode length and discriminator accuracy goes to `<out>.log.csv`.

Two bases: PD targets (tracking.TrackingEnv, a hinge residual) or the whole-body QP
(`DynamicsTrainConfig.qp_base`, wbc_env.WbcTrackingEnv, a task-target residual from zero).
"""

from __future__ import annotations

import csv
import functools
import platform
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import torch
from tqdm import tqdm

from services.dynamics.amp import FRAME_DIM, WINDOW, Discriminator, RealMotion
from services.dynamics.env import BaseControl
from services.dynamics.policy import ActorCritic
from services.dynamics.ppo import PPOConfig, Rollout, update
from services.dynamics.reference import Reference
from services.dynamics.terrain import MAP_DIM
from services.dynamics.tracking import TrackingConfig, amp_features, make_tracking_env
from services.dynamics.wbc_config import QP_BASE_VERSION
from services.dynamics.wbc_env import QP_BOUNDS, make_wbc_env
from services.weights.checkpoint import check_resumable, file_sha256, save_atomic

# Settings added after checkpoints were written: those lacking one were trained with this value.
LEGACY_DEFAULTS = {"odometry": False, "anchor_xy": False, "root_vel_reward": False,
                   "qp_base_version": 0}
# Settings a resumed run may change: budget and machine, not what is learned.
RESUMABLE_OVERRIDES = ("minutes", "max_iterations", "checkpoint_minutes", "update_threads",
                       "workers")


@dataclass
class DynamicsTrainConfig:
    """Hyper-parameters; defaults are the shipped policy's."""

    sequences: int = 64
    envs: int = 64
    workers: int = 2
    horizon: int = 32
    minutes: float = 120.0
    seed: int = 0
    hidden: tuple[int, ...] = (512, 256)
    lr: float = 1e-4
    ppo_epochs: int = 5
    minibatches: int = 4
    max_residual: float = 0.5
    init_log_std: float = -2.5  # residual noise std 0.5·e^-2.5 ≈ 0.04 rad: more topples PD+balance
    task_weight: float = 0.5
    amp_weight: float = 0.5
    disc_lr: float = 1e-4
    disc_hidden: tuple[int, ...] = (256, 128)
    disc_batch: int = 256
    disc_updates: int = 2
    episode_frames: int = 300
    # termination: a fall (pelvis below min_root_height) or any body farther than fall_distance
    # from the truth. PHC's 0.5 m assumes the policy sees its reference exactly; here the
    # estimate drifts from the truth unobservably, and inference never stops a drifting
    # humanoid, so the policy has to learn to stay up in drifted states too.
    fall_distance: float = 1.0
    min_root_height: float = 0.5
    # the imitation positions and that distance are taken with the simulated root moved
    # horizontally over the truth's: the policy sees velocity differences only, so its
    # horizontal drift from the truth (the estimate's integrated velocity error) is not its
    # to correct. Over 80 episodes of a policy trained without it, every terminated one ended
    # on the distance, none on the pelvis height; the root-relative pose was then within 0.37 m
    # of the truth's in a tenth of them (median 0.71 m).
    anchor_xy: bool = True
    # ... and then the pelvis's horizontal velocity is rewarded instead (rewards.ROOT_VEL_WEIGHTS):
    # 30 min of training with anchor_xy alone raised the simulated frames 76.9 -> 79.1 % but the
    # 10 s drift from the truth went 1.13 -> 1.31 m (16 unseen sessions)
    root_vel_reward: bool = True
    # PHC uses 0.0005; PD tracking of the noisy estimate here draws ~2 kW, where 0.0005 would
    # outweigh the whole imitation reward, so the penalty is scaled to ~0.2 of it.
    power_weight: float = 0.0001
    angle_noise: float = 0.02
    vel_noise: float = 0.05
    checkpoint_minutes: float = 3.0
    # torch threads for the PPO update: both cores, since the env workers idle meanwhile
    # (25 PPO iterations: 810 samples/s with 1, 942 with 2); collection stays on one
    # thread, because OpenMP spin-waits collapse (10x) whenever anything else wants the cores
    update_threads: int = 2
    max_iterations: int = 0  # 0: until the time budget is spent
    # the base the residual acts around (env.base_targets): balance feedforward, velocity lead.
    # Stored flat (as_dict: balance, velocity_lead), as checkpoints have always had it.
    control: BaseControl = BaseControl()
    # KL-adaptive step size: lr ÷ 1.5 when an update's approx KL exceeds 2 × target, × 1.5
    # below target / 2, within [lr_min, lr_max]
    target_kl: float = 0.01
    lr_min: float = 1e-5
    lr_max: float = 5e-4
    # warm start (a fresh run only): the policy, its observation normaliser and the
    # discriminator from this DynamicsNet file; its training time counts in the total
    init_from: str = ""
    # the estimate's stride-mean velocities from the foot-IMU odometry (kinematics.fusion);
    # runs before it existed trained without (a checkpoint lacking the key resumes as False)
    odometry: bool = True
    # the version of the QP base trained on (wbc_config.QP_BASE_VERSION); 0 on the PD base
    qp_base_version: int = 0

    def __post_init__(self) -> None:
        if self.control.wbc and self.max_residual != 1.0:
            raise ValueError(f"max_residual={self.max_residual}: on the QP base the policy's "
                             "action is normalised (wbc_env.ResidualBounds scales it); use 1.0")
        if self.control.wbc and not self.anchor_xy:
            raise ValueError("the QP base runs in the estimate's frame: its imitation reward "
                             "needs anchor_xy (drop --no-anchor-xy)")

    @classmethod
    def qp_base(cls, **overrides: Any) -> DynamicsTrainConfig:
        """The settings of the QP-base lineage; `overrides` as the constructor's."""
        base: dict[str, Any] = {
            "control": BaseControl(balance=False, velocity_lead=False, wbc=True),
            "max_residual": 1.0,
            # exploration std e^-1.6 ≈ 0.2 of each bound: 1.7° posture, 1 cm root, 2 cm landing
            "init_log_std": -1.6,
            "qp_base_version": QP_BASE_VERSION,
        }
        return cls(**{**base, **overrides})

    def as_dict(self) -> dict[str, Any]:
        """`asdict` with `control` flattened in place into its keys: the form checkpoints and
        the manifest store, and the resume check compares."""
        out: dict[str, Any] = {}
        for k, v in asdict(self).items():
            if k == "control":
                out.update(self.control.as_dict())
            else:
                out[k] = v
        return out


def build_references(data: Path, limit: int, kinematics_weights: Path,
                     odometry: bool = True) -> list[Reference]:
    """References (estimate + truth) for the first `limit` sessions of a synthetic set."""
    from services.kinematics.infer import estimate, load_model
    from services.sensors.format import read_session

    model = load_model(kinematics_weights)
    files = sorted(data.glob("*.npz"))[:limit]
    if not files:
        raise FileNotFoundError(f"no .npz session files in {data}")
    refs = []
    for f in files:
        s = read_session(f)
        refs.append(Reference.from_estimate(estimate(s, model, odometry), s, with_truth=True,
                                            mask_insoles=model.mask_insoles, name=f.name))
    return refs


def _subset_env(index: int, refs: list[Reference], envs: int, seed: int,
                config: TrackingConfig):
    """Environment `index` (on the QP base with config.control.wbc) tracks every envs-th
    reference from `index` on: each holds MuJoCo models for only its own few subjects."""
    subset = refs[index % envs::envs] or [refs[index % len(refs)]]
    make = make_wbc_env if config.control.wbc else make_tracking_env
    return make(index, subset, seed=seed, config=config)


def _warm_start(path: Path, model: ActorCritic, disc: Discriminator) -> dict:
    """Load a DynamicsNet file's policy and discriminator into the fresh networks; returns
    what the manifest records of it (file, sha256, its own training time)."""
    if not path.exists():
        raise FileNotFoundError(f"init_from: {path} does not exist")
    ck = torch.load(path, map_location="cpu", weights_only=False)
    if ck.get("kind") != "dynamics":
        raise ValueError(f"init_from: {path} is not a DynamicsNet file")
    mismatch = sorted(k for k in ("obs_dim", "act_dim", "hidden", "max_residual", "map_dim")
                      if ck["policy_config"].get(k) != model.config.get(k))
    if mismatch or ck["disc_config"] != disc.config:
        raise ValueError(f"init_from: {path} has other network shapes "
                         f"({', '.join(mismatch) or 'discriminator'})")
    model.load_state_dict(ck["policy"])
    disc.load_state_dict(ck["disc"])
    prior = ck.get("train", {})
    total = prior.get("total_training_min", prior.get("wall_time_min", 0.0))
    return {"file": str(path), "sha256": file_sha256(path),
            "iterations": prior.get("iterations"), "samples": prior.get("samples"),
            "controller": ck.get("controller", {}), "total_training_min": total}


def adapt_lr(opt: torch.optim.Optimizer, approx_kl: float, cfg: DynamicsTrainConfig) -> float:
    """KL-adaptive step size (see DynamicsTrainConfig.target_kl); returns the new lr."""
    for g in opt.param_groups:
        lr = g["lr"]
        if approx_kl > 2.0 * cfg.target_kl:
            lr /= 1.5
        elif approx_kl < 0.5 * cfg.target_kl:
            lr *= 1.5
        g["lr"] = float(np.clip(lr, cfg.lr_min, cfg.lr_max))
    return float(opt.param_groups[0]["lr"])


LOG_FIELDS = ["iteration", "samples", "elapsed_s", "samples_per_s", "mean_return",
              "mean_episode_len", "imitation", "amp_reward", "power", "disc_acc", "disc_loss",
              "policy_loss", "value_loss", "approx_kl", "clip_frac", "action_std", "lr"]


def log_fields(cfg: DynamicsTrainConfig) -> list[str]:
    """The CSV log's columns: LOG_FIELDS, and the QP fallbacks on the QP base."""
    return LOG_FIELDS + (["qp_fallbacks_per_1000"] if cfg.control.wbc else [])


def _tracking_config(cfg: DynamicsTrainConfig) -> TrackingConfig:
    return TrackingConfig(episode_frames=cfg.episode_frames, angle_noise=cfg.angle_noise,
                          fall_distance=cfg.fall_distance, min_root_height=cfg.min_root_height,
                          vel_noise=cfg.vel_noise, power_weight=cfg.power_weight,
                          control=cfg.control, anchor_xy=cfg.anchor_xy,
                          root_vel_reward=cfg.root_vel_reward)


@dataclass
class _Nets:
    """The policy, the discriminator and their optimisers."""

    model: ActorCritic
    disc: Discriminator
    opt: torch.optim.Optimizer
    dopt: torch.optim.Optimizer


@dataclass
class _Progress:
    """What a checkpoint carries besides the networks: iterations, samples, training time,
    the sampler's generator and the last log record."""

    rng: np.random.Generator
    it: int = 0
    samples: int = 0
    elapsed: float = 0.0
    rec: dict = field(default_factory=dict)


def _resume(ckpt: Path, cfg: DynamicsTrainConfig, nets: _Nets) -> _Progress:
    """Load a training checkpoint (its settings checked against cfg) into nets and restore
    torch's random state."""
    c = torch.load(ckpt, weights_only=False)
    check_resumable(c["config"], cfg.as_dict(), RESUMABLE_OVERRIDES, ckpt, LEGACY_DEFAULTS)
    nets.model.load_state_dict(c["model"])
    nets.disc.load_state_dict(c["disc"])
    nets.opt.load_state_dict(c["opt"])
    nets.dopt.load_state_dict(c["dopt"])
    torch.set_rng_state(c["torch_rng"])
    return _Progress(rng=c["rng"], it=c["iteration"], samples=c["samples"],
                     elapsed=c["elapsed_s"], rec=c.get("last_log", {}))


def _save_ckpt(ckpt: Path, cfg: DynamicsTrainConfig, nets: _Nets, prog: _Progress) -> None:
    save_atomic({"config": cfg.as_dict(), "model": nets.model.state_dict(),
                 "disc": nets.disc.state_dict(), "opt": nets.opt.state_dict(),
                 "dopt": nets.dopt.state_dict(), "iteration": prog.it, "samples": prog.samples,
                 "elapsed_s": prog.elapsed, "rng": prog.rng, "torch_rng": torch.get_rng_state(),
                 "last_log": prog.rec}, ckpt)


class _Collector:
    """The environments' running state across iterations (observations, the AMP windows,
    episode returns) and the horizon-long rollout of one iteration."""

    def __init__(self, obs: np.ndarray, n: int) -> None:
        self.obs = obs
        self.hist = np.zeros((n, WINDOW, FRAME_DIM), np.float32)
        self.fresh = np.ones(n, bool)
        self.ep_ret, self.ep_len = np.zeros(n), np.zeros(n)
        self.done_ret: list[float] = []
        self.done_len: list[float] = []

    def collect(self, venv: Any, model: ActorCritic, disc: Discriminator,
                cfg: DynamicsTrainConfig) -> tuple[Rollout, np.ndarray, dict[str, float]]:
        """cfg.horizon steps of every environment: the PPO rollout, the AMP windows the policy
        made (the discriminator's fakes) and the mean imitation, AMP reward and power."""
        N = self.fresh.shape[0]
        buf: dict[str, list] = {k: [] for k in ("obs", "act", "logp", "val", "rew", "done",
                                                 "term", "nval", "fake")}
        imit, ampr, pw, fallback = [], [], [], []
        for _ in range(cfg.horizon):
            a, logp, v = model.act(torch.as_tensor(self.obs))
            step = venv.step(model.residual(a).numpy().astype(np.float64))
            feats = amp_features(step.info)
            self.hist = np.roll(self.hist, -1, axis=1)
            self.hist[:, -1] = feats
            self.hist[self.fresh] = feats[self.fresh][:, None]
            win = self.hist.reshape(N, -1)
            r_amp = disc.reward(torch.as_tensor(win)).numpy()
            reward = np.where(step.info["unstable"], 0.0, cfg.task_weight
                              * step.info["reward_task"] + cfg.amp_weight * r_amp)
            done = step.done
            nval = np.zeros(N)
            if done.any():
                with torch.no_grad():
                    nval[done] = model.distribution(
                        torch.as_tensor(step.final_obs[done]))[1].numpy()
            for k, x in (("obs", self.obs), ("act", a.numpy()), ("logp", logp.numpy()),
                         ("val", v.numpy()), ("rew", reward), ("done", done),
                         ("term", step.terminated), ("nval", nval), ("fake", win)):
                buf[k].append(np.asarray(x))
            imit.append(step.info["imitation"].mean())
            ampr.append(r_amp.mean())
            pw.append(step.info["power"].mean())
            fallback.append(step.info.get("qp_fallback", np.zeros(1)).mean())
            self._episodes(reward, done)
            self.fresh = done.copy()
            self.obs = step.obs
        with torch.no_grad():
            last_v = model.distribution(torch.as_tensor(self.obs))[1].numpy()
        roll = Rollout(obs=np.stack(buf["obs"]), actions=np.stack(buf["act"]),
                       logp=np.stack(buf["logp"]), values=np.stack(buf["val"]),
                       rewards=np.stack(buf["rew"]), dones=np.stack(buf["done"]).astype(float),
                       terminal=np.stack(buf["term"]).astype(float), last_values=last_v,
                       next_values=np.stack(buf["nval"]))
        fake = np.stack(buf["fake"]).reshape(-1, self.hist.shape[1] * self.hist.shape[2])
        return roll, fake, {"imitation": float(np.mean(imit)),
                            "amp_reward": float(np.mean(ampr)), "power": float(np.mean(pw)),
                            "qp_fallbacks_per_1000": 1000.0 * float(np.mean(fallback))}

    def _episodes(self, reward: np.ndarray, done: np.ndarray) -> None:
        self.ep_ret += reward
        self.ep_len += 1
        for i in np.flatnonzero(done):
            self.done_ret.append(self.ep_ret[i])
            self.done_len.append(self.ep_len[i])
            self.ep_ret[i] = self.ep_len[i] = 0

    def means(self) -> dict[str, float]:
        """Mean return and length of the last 100 finished episodes (NaN before the first)."""
        return {"mean_return": (float(np.mean(self.done_ret[-100:])) if self.done_ret
                                else float("nan")),
                "mean_episode_len": (float(np.mean(self.done_len[-100:])) if self.done_len
                                     else float("nan"))}


def _update_disc(nets: _Nets, fake: np.ndarray, real: RealMotion, rng: np.random.Generator,
                 cfg: DynamicsTrainConfig) -> dict[str, float]:
    """cfg.disc_updates discriminator steps on the policy's windows against real motion."""
    dstats: dict[str, float] = {}
    for _ in range(cfg.disc_updates):
        fb = fake[rng.choice(fake.shape[0], size=min(cfg.disc_batch, fake.shape[0]))]
        rb = real.sample(fb.shape[0])
        nets.disc.norm.update(torch.as_tensor(np.concatenate([rb, fb])))
        dl, dstats = nets.disc.loss(torch.as_tensor(rb), torch.as_tensor(fb))
        nets.dopt.zero_grad()
        dl.backward()
        nets.dopt.step()
    return dstats


def _update_policy(nets: _Nets, roll: Rollout, ppo: PPOConfig, rng: np.random.Generator,
                   cfg: DynamicsTrainConfig) -> dict[str, float]:
    """The PPO update, the learning rate adapted to its KL, then the observation normaliser
    (after the update: the ratios in it compare policies under one normalisation)."""
    pstats = update(nets.model, nets.opt, roll, ppo, rng)
    adapt_lr(nets.opt, pstats["approx_kl"], cfg)
    nets.model.norm.update(torch.as_tensor(roll.obs.reshape(-1, roll.obs.shape[-1])))
    return pstats


def _log_record(prog: _Progress, samples_per_s: float, episodes: dict[str, float],
                dstats: dict[str, float], pstats: dict[str, float], nets: _Nets) -> dict:
    """One iteration's line of the CSV log (LOG_FIELDS)."""
    return {"iteration": prog.it, "samples": prog.samples, "elapsed_s": round(prog.elapsed, 1),
            "samples_per_s": round(samples_per_s, 1), **episodes,
            "disc_acc": dstats.get("disc_acc", float("nan")),
            "disc_loss": dstats.get("disc_loss", float("nan")),
            "action_std": nets.model.log_std.detach().exp().mean().item(),
            "lr": nets.opt.param_groups[0]["lr"], **pstats}


def _open_log(path: Path, fresh: bool, fields: list[str]) -> tuple[Any, csv.DictWriter]:
    """The CSV log: a new file (with its header) for a fresh run or a missing log, else
    appended to."""
    new_log = not path.exists() or fresh
    f = path.open("w" if new_log else "a", newline="")
    log = csv.DictWriter(f, fieldnames=fields)
    if new_log:
        log.writeheader()
    return f, log


def _summary(data: Path, out: Path, cfg: DynamicsTrainConfig, refs: list[Reference],
             kinematics_weights: Path, prog: _Progress, warm: dict | None) -> dict:
    """What the manifest records of a finished training."""
    return {
        "file": out.name,
        "training_data": {"dir": str(data), "sequences": len(refs),
                          "hours": round(sum(r.num_frames for r in refs) / 60 / 3600, 3)},
        "kinematics_sha256": file_sha256(kinematics_weights),
        "config": cfg.as_dict(),
        "iterations": prog.it,
        "samples": prog.samples,
        "wall_time_min": round(prog.elapsed / 60, 2),
        "warm_start": warm,
        "total_training_min": round(prog.elapsed / 60
                                    + (warm or {}).get("total_training_min", 0.0), 2),
        "machine": f"{platform.machine()}, {cfg.workers} env workers",
        "last_log": {k: prog.rec.get(k) for k in log_fields(cfg)},
    }


def _write_weights(out: Path, cfg: DynamicsTrainConfig, model: ActorCritic,
                   disc: Discriminator, summary: dict) -> None:
    """The DynamicsNet file rollout loads (on the QP base with the residual's bounds)."""
    weights = {"kind": "dynamics", "policy_config": model.config,
               "controller": cfg.control.as_dict(),
               "disc_config": disc.config, "policy": model.state_dict(),
               "disc": disc.state_dict(), "train": summary}
    if cfg.control.wbc:  # what a normalised action meant in training (rollout scales by it)
        weights["residual_bounds"] = summary["residual_bounds"] = QP_BOUNDS.as_dict()
    save_atomic(weights, out)


def train(data: Path, out: Path, cfg: DynamicsTrainConfig, kinematics_weights: Path,
          progress: bool = True, manifest_name: str | None = "dynamics") -> dict:
    """Train (or resume) DynamicsNet and write `out`; returns the manifest summary."""
    from services.dynamics.vec_env import VecEnv
    from services.weights.manifest import update_entry

    torch.set_num_threads(1)
    torch.manual_seed(cfg.seed)
    rng = np.random.default_rng(cfg.seed)
    refs = build_references(data, cfg.sequences, kinematics_weights, cfg.odometry)
    real = RealMotion(refs, np.random.default_rng(cfg.seed + 1))
    factory = functools.partial(_subset_env, refs=refs, envs=cfg.envs, seed=cfg.seed,
                                config=_tracking_config(cfg))
    venv = VecEnv(factory, cfg.envs, num_workers=cfg.workers)
    obs_dim, act_dim = venv.get_attr("obs_dim")[0], venv.get_attr("act_dim")[0]

    model = ActorCritic(obs_dim, act_dim, tuple(cfg.hidden), cfg.init_log_std,
                        cfg.max_residual, map_dim=MAP_DIM)
    if cfg.control.wbc:  # the untrained policy is exactly the QP base
        model.zero_mean()
    disc = Discriminator(tuple(cfg.disc_hidden))
    nets = _Nets(model, disc, torch.optim.Adam(model.parameters(), lr=cfg.lr),
                 torch.optim.Adam(disc.parameters(), lr=cfg.disc_lr))
    ppo = PPOConfig(lr=cfg.lr, epochs=cfg.ppo_epochs, minibatches=cfg.minibatches)
    prog = _Progress(rng=rng)
    ckpt = out.with_suffix(".ckpt")
    warm = _warm_start(Path(cfg.init_from), model, disc) if cfg.init_from else None
    log_path = out.with_suffix(".log.csv")
    out.parent.mkdir(parents=True, exist_ok=True)
    if ckpt.exists():
        prog = _resume(ckpt, cfg, nets)  # resuming: the warm start is in it already

    fields = log_fields(cfg)
    log_f, log = _open_log(log_path, prog.it == 0, fields)

    N, H = cfg.envs, cfg.horizon
    col = _Collector(venv.reset(), N)
    t_start = time.monotonic() - prog.elapsed
    last_ckpt = time.monotonic()
    bar = tqdm(disable=not progress, desc="dynamics", unit="it")
    while True:
        prog.elapsed = time.monotonic() - t_start
        if prog.elapsed > cfg.minutes * 60 or (cfg.max_iterations
                                               and prog.it >= cfg.max_iterations):
            break
        t_it = time.monotonic()
        roll, fake, means = col.collect(venv, model, disc, cfg)
        torch.set_num_threads(cfg.update_threads)  # the env workers idle during updates
        dstats = _update_disc(nets, fake, real, prog.rng, cfg)
        pstats = _update_policy(nets, roll, ppo, prog.rng, cfg)
        torch.set_num_threads(1)
        prog.it += 1
        prog.samples += N * H
        prog.elapsed = time.monotonic() - t_start
        prog.rec = _log_record(prog, N * H / (time.monotonic() - t_it),
                               {**col.means(), **means}, dstats, pstats, nets)
        log.writerow({k: prog.rec.get(k) for k in fields})
        log_f.flush()
        rec = prog.rec
        bar.update(1)
        bar.set_postfix(ret=f"{rec['mean_return']:.2f}", len=f"{rec['mean_episode_len']:.0f}",
                        sps=f"{rec['samples_per_s']:.0f}", dacc=f"{rec['disc_acc']:.2f}")
        if time.monotonic() - last_ckpt > cfg.checkpoint_minutes * 60:
            _save_ckpt(ckpt, cfg, nets, prog)
            last_ckpt = time.monotonic()
    _save_ckpt(ckpt, cfg, nets, prog)
    venv.close()
    log_f.close()
    bar.close()

    out.parent.mkdir(parents=True, exist_ok=True)
    summary = _summary(data, out, cfg, refs, kinematics_weights, prog, warm)
    _write_weights(out, cfg, model, disc, summary)
    summary["sha256"] = file_sha256(out)
    if manifest_name:
        update_entry(out.parent, manifest_name, summary)
    return summary
