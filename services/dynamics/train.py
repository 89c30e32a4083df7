"""Training of DynamicsNet: PPO + AMP over vectorised MuJoCo environments on the CPU.

The policy tracks the *frozen shipped KinematicsNet* run on noisy synthetic sensors; its
imitation reward compares the simulation with the truth, so it learns to correct estimation
errors. Reward = task_weight · (imitation − power penalty) + amp_weight · AMP reward.
Resumable: everything is checkpointed to `<out>.ckpt` every few minutes; a CSV log with
samples/s, returns, episode length and discriminator accuracy goes to `<out>.log.csv`.
"""

from __future__ import annotations

import csv
import functools
import platform
import time
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch
from tqdm import tqdm

from services.dynamics.amp import FRAME_DIM, WINDOW, Discriminator
from services.dynamics.env import BaseControl
from services.dynamics.policy import ActorCritic
from services.dynamics.ppo import PPOConfig, Rollout, update
from services.dynamics.reference import Reference
from services.dynamics.terrain import MAP_DIM
from services.dynamics.tracking import TrackingConfig, amp_features, make_tracking_env
from services.weights.checkpoint import check_resumable, file_sha256, save_atomic

# Settings added after checkpoints were written: those lacking one were trained with this value.
LEGACY_DEFAULTS = {"odometry": False, "anchor_xy": False, "root_vel_reward": False}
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
    """Environment `index` tracks every envs-th reference from `index` on, so each holds
    MuJoCo models for only its own few subjects (a model per subject per env adds up)."""
    subset = refs[index % envs::envs] or [refs[index % len(refs)]]
    return make_tracking_env(index, subset, seed=seed, config=config)


class RealMotion:
    """Windows of reference (truth) motion: the discriminator's positive samples."""

    def __init__(self, refs: list[Reference], rng: np.random.Generator) -> None:
        self.frames = [r.amp_frames() for r in refs]
        self.rng = rng
        lens = np.array([max(f.shape[0] - WINDOW + 1, 0) for f in self.frames], float)
        self.p = lens / lens.sum()

    def sample(self, n: int) -> np.ndarray:
        refs = self.rng.choice(len(self.frames), size=n, p=self.p)
        out = []
        for i in refs:
            f = self.frames[i]
            a = int(self.rng.integers(0, f.shape[0] - WINDOW + 1))
            out.append(f[a:a + WINDOW].reshape(-1))
        return np.stack(out)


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
    tcfg = TrackingConfig(episode_frames=cfg.episode_frames, angle_noise=cfg.angle_noise,
                          fall_distance=cfg.fall_distance, min_root_height=cfg.min_root_height,
                          vel_noise=cfg.vel_noise, power_weight=cfg.power_weight,
                          control=cfg.control, anchor_xy=cfg.anchor_xy,
                          root_vel_reward=cfg.root_vel_reward)
    factory = functools.partial(_subset_env, refs=refs, envs=cfg.envs, seed=cfg.seed,
                                config=tcfg)
    venv = VecEnv(factory, cfg.envs, num_workers=cfg.workers)
    obs_dim, act_dim = venv.get_attr("obs_dim")[0], venv.get_attr("act_dim")[0]

    model = ActorCritic(obs_dim, act_dim, tuple(cfg.hidden), cfg.init_log_std,
                        cfg.max_residual, map_dim=MAP_DIM)
    disc = Discriminator(tuple(cfg.disc_hidden))
    opt = torch.optim.Adam(model.parameters(), lr=cfg.lr)
    dopt = torch.optim.Adam(disc.parameters(), lr=cfg.disc_lr)
    ppo = PPOConfig(lr=cfg.lr, epochs=cfg.ppo_epochs, minibatches=cfg.minibatches)
    it, samples, elapsed = 0, 0, 0.0
    rec: dict = {}
    ckpt = out.with_suffix(".ckpt")
    warm = _warm_start(Path(cfg.init_from), model, disc) if cfg.init_from else None
    log_path = out.with_suffix(".log.csv")
    out.parent.mkdir(parents=True, exist_ok=True)
    if ckpt.exists():
        c = torch.load(ckpt, weights_only=False)  # resuming: the warm start is in it already
        check_resumable(c["config"], cfg.as_dict(), RESUMABLE_OVERRIDES, ckpt, LEGACY_DEFAULTS)
        model.load_state_dict(c["model"])
        disc.load_state_dict(c["disc"])
        opt.load_state_dict(c["opt"])
        dopt.load_state_dict(c["dopt"])
        it, samples, elapsed, rng = c["iteration"], c["samples"], c["elapsed_s"], c["rng"]
        torch.set_rng_state(c["torch_rng"])
        rec = c.get("last_log", {})

    def save_ckpt() -> None:
        save_atomic({"config": cfg.as_dict(), "model": model.state_dict(),
                     "disc": disc.state_dict(), "opt": opt.state_dict(),
                     "dopt": dopt.state_dict(), "iteration": it, "samples": samples,
                     "elapsed_s": elapsed, "rng": rng, "torch_rng": torch.get_rng_state(),
                     "last_log": rec}, ckpt)

    fields = ["iteration", "samples", "elapsed_s", "samples_per_s", "mean_return",
              "mean_episode_len", "imitation", "amp_reward", "power", "disc_acc", "disc_loss",
              "policy_loss", "value_loss", "approx_kl", "clip_frac", "action_std", "lr"]
    new_log = not log_path.exists() or it == 0
    log_f = log_path.open("w" if new_log else "a", newline="")
    log = csv.DictWriter(log_f, fieldnames=fields)
    if new_log:
        log.writeheader()

    N, H = cfg.envs, cfg.horizon
    obs = venv.reset()
    hist = np.zeros((N, WINDOW, FRAME_DIM), np.float32)
    fresh = np.ones(N, bool)
    ep_ret, ep_len = np.zeros(N), np.zeros(N)
    done_ret: list[float] = []
    done_len: list[float] = []
    t_start = time.monotonic() - elapsed
    last_ckpt = time.monotonic()
    bar = tqdm(disable=not progress, desc="dynamics", unit="it")
    while True:
        elapsed = time.monotonic() - t_start
        if elapsed > cfg.minutes * 60 or (cfg.max_iterations and it >= cfg.max_iterations):
            break
        t_it = time.monotonic()
        buf = {k: [] for k in ("obs", "act", "logp", "val", "rew", "done", "term", "nval",
                               "fake")}
        imit, ampr, pw = [], [], []
        for _ in range(H):
            ot = torch.as_tensor(obs)
            a, logp, v = model.act(ot)
            step = venv.step(model.residual(a).numpy().astype(np.float64))
            feats = amp_features(step.info)
            hist = np.roll(hist, -1, axis=1)
            hist[:, -1] = feats
            hist[fresh] = feats[fresh][:, None]
            win = hist.reshape(N, -1)
            r_amp = disc.reward(torch.as_tensor(win)).numpy()
            r_task = step.info["reward_task"]
            reward = np.where(step.info["unstable"], 0.0,
                              cfg.task_weight * r_task + cfg.amp_weight * r_amp)
            done = step.done
            nval = np.zeros(N)
            if done.any():
                with torch.no_grad():
                    nval[done] = model.distribution(
                        torch.as_tensor(step.final_obs[done]))[1].numpy()
            for k, x in (("obs", obs), ("act", a.numpy()), ("logp", logp.numpy()),
                         ("val", v.numpy()), ("rew", reward), ("done", done),
                         ("term", step.terminated), ("nval", nval), ("fake", win)):
                buf[k].append(np.asarray(x))
            imit.append(step.info["imitation"].mean())
            ampr.append(r_amp.mean())
            pw.append(step.info["power"].mean())
            ep_ret += reward
            ep_len += 1
            for i in np.flatnonzero(done):
                done_ret.append(ep_ret[i])
                done_len.append(ep_len[i])
                ep_ret[i] = ep_len[i] = 0
            fresh = done.copy()
            obs = step.obs
        with torch.no_grad():
            last_v = model.distribution(torch.as_tensor(obs))[1].numpy()
        roll = Rollout(obs=np.stack(buf["obs"]), actions=np.stack(buf["act"]),
                       logp=np.stack(buf["logp"]), values=np.stack(buf["val"]),
                       rewards=np.stack(buf["rew"]), dones=np.stack(buf["done"]).astype(float),
                       terminal=np.stack(buf["term"]).astype(float), last_values=last_v,
                       next_values=np.stack(buf["nval"]))
        torch.set_num_threads(cfg.update_threads)  # the env workers idle during updates
        fake = np.stack(buf["fake"]).reshape(-1, hist.shape[1] * hist.shape[2])
        dstats: dict[str, float] = {}
        for _ in range(cfg.disc_updates):
            fb = fake[rng.choice(fake.shape[0], size=min(cfg.disc_batch, fake.shape[0]))]
            rb = real.sample(fb.shape[0])
            disc.norm.update(torch.as_tensor(np.concatenate([rb, fb])))
            dl, dstats = disc.loss(torch.as_tensor(rb), torch.as_tensor(fb))
            dopt.zero_grad()
            dl.backward()
            dopt.step()
        pstats = update(model, opt, roll, ppo, rng)
        adapt_lr(opt, pstats["approx_kl"], cfg)
        # after the update: the ratios above compare policies under one normalisation
        model.norm.update(torch.as_tensor(roll.obs.reshape(-1, obs_dim)))
        torch.set_num_threads(1)
        it += 1
        samples += N * H
        elapsed = time.monotonic() - t_start
        rec = {"iteration": it, "samples": samples, "elapsed_s": round(elapsed, 1),
               "samples_per_s": round(N * H / (time.monotonic() - t_it), 1),
               "mean_return": float(np.mean(done_ret[-100:])) if done_ret else float("nan"),
               "mean_episode_len": float(np.mean(done_len[-100:])) if done_len else float("nan"),
               "imitation": float(np.mean(imit)), "amp_reward": float(np.mean(ampr)),
               "power": float(np.mean(pw)), "disc_acc": dstats.get("disc_acc", float("nan")),
               "disc_loss": dstats.get("disc_loss", float("nan")),
               "action_std": model.log_std.detach().exp().mean().item(),
               "lr": opt.param_groups[0]["lr"], **pstats}
        log.writerow({k: rec.get(k) for k in fields})
        log_f.flush()
        bar.update(1)
        bar.set_postfix(ret=f"{rec['mean_return']:.2f}", len=f"{rec['mean_episode_len']:.0f}",
                        sps=f"{rec['samples_per_s']:.0f}", dacc=f"{rec['disc_acc']:.2f}")
        if time.monotonic() - last_ckpt > cfg.checkpoint_minutes * 60:
            save_ckpt()
            last_ckpt = time.monotonic()
    save_ckpt()
    venv.close()
    log_f.close()
    bar.close()

    out.parent.mkdir(parents=True, exist_ok=True)
    summary = {
        "file": out.name,
        "training_data": {"dir": str(data), "sequences": len(refs),
                          "hours": round(sum(r.num_frames for r in refs) / 60 / 3600, 3)},
        "kinematics_sha256": file_sha256(kinematics_weights),
        "config": cfg.as_dict(),
        "iterations": it,
        "samples": samples,
        "wall_time_min": round(elapsed / 60, 2),
        "warm_start": warm,
        "total_training_min": round(elapsed / 60 + (warm or {}).get("total_training_min", 0.0),
                                    2),
        "machine": f"{platform.machine()}, {cfg.workers} env workers",
        "last_log": {k: rec.get(k) for k in fields},
    }
    save_atomic({"kind": "dynamics", "policy_config": model.config,
                 "controller": cfg.control.as_dict(),
                 "disc_config": disc.config, "policy": model.state_dict(),
                 "disc": disc.state_dict(), "train": summary}, out)
    summary["sha256"] = file_sha256(out)
    if manifest_name:
        update_entry(out.parent, manifest_name, summary)
    return summary
