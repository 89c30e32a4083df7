"""Training of KinematicsNet: stage pre-training, then joint fine-tuning (DESIGN §1, §6).

Resumable: the full training state is checkpointed to `<out>.ckpt` every epoch and every few
minutes; running the same command again continues from it.
"""

from __future__ import annotations

import json
import platform
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np
import torch
from tqdm import tqdm

from services.kinematics.data import Sequence, WindowSampler, load_dir
from services.kinematics.features import NUM_INPUTS
from services.kinematics.model import STAGES, KinematicsNet, split_targets
from services.weights.checkpoint import check_resumable, file_sha256, save_atomic


@dataclass
class TrainConfig:
    """Hyper-parameters; defaults are the shipped model's."""

    hidden: int = 160
    layers: int = 2
    dropout: float = 0.2
    batch: int = 32
    window: int = 200
    finetune_window: int = 400
    lr: float = 1e-3
    finetune_lr: float = 3e-4
    teacher_noise: float = 0.03
    pretrain_epochs: int = 30
    finetune_epochs: int = 20
    patience: int = 4
    minutes: float = 85.0
    pretrain_share: float = 0.6
    seed: int = 0
    threads: int = 2
    mask_insoles: bool = False
    val_fraction: float = 0.05
    epoch_frames: int = 0  # 0: one pass over the training frames per epoch
    checkpoint_minutes: float = 3.0
    init_from: str = ""  # start from these KinematicsNet weights (and their normalisation)


@dataclass
class TrainState:
    phase: str = "pretrain"
    epoch: int = 0
    best_val: float = float("inf")
    bad_epochs: int = 0
    elapsed_s: float = 0.0
    history: list[dict] = field(default_factory=list)


# Settings a resumed run may change: they set the budget, the machine and how often it
# validates, not the model.
RESUMABLE_OVERRIDES = ("minutes", "threads", "checkpoint_minutes", "epoch_frames")


def stage_weights(seqs: list[Sequence]) -> dict[str, float]:
    """1 / variance of each stage's targets, so the four MSEs are on one scale."""
    y = np.concatenate([s.y for s in seqs[:200]], axis=0)
    parts = split_targets(torch.from_numpy(y))
    return {k: float(1.0 / max(v.var().item(), 1e-6)) for k, v in parts.items()}


def loss_terms(out: dict[str, torch.Tensor], truth: dict[str, torch.Tensor],
               w: dict[str, float]) -> dict[str, torch.Tensor]:
    return {k: w[k] * torch.mean((out[k] - truth[k]) ** 2) for k in STAGES}


@torch.no_grad()
def validate(model: KinematicsNet, seqs: list[Sequence], w: dict[str, float]) -> dict:
    """Chained (deployment) inference on whole validation sequences."""
    model.eval()
    tot = {k: 0.0 for k in STAGES}
    err_fp, n = 0.0, 0
    for s in seqs:
        x = torch.from_numpy(s.x)[None]
        y = split_targets(torch.from_numpy(s.y)[None])
        out = model(x)
        for k, v in loss_terms(out, y, w).items():
            tot[k] += v.item() / len(seqs)
        d = (out["fp"] - y["fp"]).view(-1, 23, 3).norm(dim=-1) * s.scale
        err_fp += d.sum().item()
        n += d.numel()
    model.train()
    return {"loss": sum(tot.values()), **{f"loss_{k}": v for k, v in tot.items()},
            "fp_mpjpe_mm": 1000 * err_fp / max(n, 1)}


def _split(seqs: list[Sequence], frac: float, seed: int) -> tuple[list, list]:
    idx = np.random.default_rng(seed).permutation(len(seqs))
    n_val = max(1, int(round(frac * len(seqs)))) if len(seqs) > 1 else 0
    val = [seqs[i] for i in sorted(idx[:n_val])]
    train = [seqs[i] for i in sorted(idx[n_val:])] or val
    return train, val


def _normalisation(model: KinematicsNet, seqs: list[Sequence]) -> None:
    x = np.concatenate([s.x for s in seqs], axis=0)
    std = x.std(axis=0)
    model.in_mean.copy_(torch.from_numpy(x.mean(axis=0)))
    model.in_std.copy_(torch.from_numpy(np.where(std < 1e-4, 1.0, std).astype(np.float32)))


def _init_from(model: KinematicsNet, path: Path, cfg: TrainConfig) -> None:
    """Load a shipped checkpoint's weights and input normalisation into model (a fine-tune
    keeps the inputs on the scale its weights learned)."""
    ck = torch.load(path, map_location="cpu", weights_only=False)
    if ck.get("kind") != "kinematics":
        raise ValueError(f"--init-from {path} is not a KinematicsNet checkpoint")
    if ck["config"] != model.config:
        raise ValueError(f"--init-from {path} has architecture {ck['config']}, "
                         f"this run {model.config}")
    if bool(ck.get("mask_insoles", False)) != cfg.mask_insoles:
        raise ValueError(f"--init-from {path}: mask_insoles differs from this run's")
    model.load_state_dict(ck["state_dict"])


def save_weights(model: KinematicsNet, cfg: TrainConfig, out: Path, extra: dict) -> str:
    """Write the deployable checkpoint (weights + config); returns its sha256."""
    save_atomic({"kind": "kinematics", "config": model.config, "num_inputs": NUM_INPUTS,
                 "mask_insoles": cfg.mask_insoles, "state_dict": model.state_dict(),
                 "train": extra}, out)
    return file_sha256(out)


def _summary(data: Path, out: Path, cfg: TrainConfig, files: tuple[int, int, int], frames: int,
             state: TrainState, final: dict) -> dict:
    """What the manifest records of a finished training (files: all, train, validation)."""
    manifest_data = {}
    mf = data / "manifest.json"
    if mf.exists():
        manifest_data = json.loads(mf.read_text())
    summary = {
        "file": out.name,
        "training_data": {
            "dir": str(data), "files": files[0], "train_files": files[1],
            "val_files": files[2], "hours": round(frames / 60 / 3600, 3),
            "generator": {k: manifest_data.get(k) for k in
                          ("generator", "seed", "sequences", "seconds", "noise", "total_hours",
                           "created")
                          if k in manifest_data},
        },
        "config": asdict(cfg),
        "epochs": state.epoch,
        "wall_time_min": round(state.elapsed_s / 60, 2),
        "machine": f"{platform.machine()}, {torch.get_num_threads()} threads",
        "validation": final,
        "history": state.history,
    }
    return summary


def _resume(ckpt: Path, cfg: TrainConfig, model: KinematicsNet, opt: torch.optim.Optimizer
            ) -> tuple[TrainState, dict, np.random.Generator]:
    """Load a training checkpoint into model and opt (its settings checked against cfg) and
    restore torch's random state; returns the state, the best weights and the sampler's rng."""
    c = torch.load(ckpt, weights_only=False)
    check_resumable(c["config"], asdict(cfg), RESUMABLE_OVERRIDES, ckpt)
    model.load_state_dict(c["model"])
    opt.load_state_dict(c["optimizer"])
    state = TrainState(**c["state"])
    torch.set_rng_state(c["torch_rng"])
    return state, c["best"], c["rng"]


def _record(state: TrainState, train_loss: float, val: dict, progress: bool) -> None:
    """Append the epoch's record to the history (and print it with `progress`)."""
    rec = {"phase": state.phase, "epoch": state.epoch, "train_loss": train_loss,
           "elapsed_min": round(state.elapsed_s / 60, 2), **val}
    state.history.append(rec)
    if progress:
        tqdm.write(json.dumps(rec))


def _optimise(model: KinematicsNet, opt: torch.optim.Optimizer, sampler: WindowSampler,
              cfg: TrainConfig, weights: dict[str, float], pre: bool) -> float:
    """One optimiser step on a sampled batch (teacher-forced in pre-training); its loss."""
    xb, yb = sampler.batch(cfg.batch)
    x, y = torch.from_numpy(xb), split_targets(torch.from_numpy(yb))
    out_ = model.forward_teacher(x, y, cfg.teacher_noise) if pre else model(x)
    terms = loss_terms(out_, y, weights)
    loss = sum(terms.values())
    opt.zero_grad()
    loss.backward()
    torch.nn.utils.clip_grad_norm_(model.parameters(), 1.0)
    opt.step()
    return loss.item()


def _next_phase(state: TrainState, cfg: TrainConfig, model: KinematicsNet,
                opt: torch.optim.Optimizer, best_state: dict, val_loss: Callable[[], float]
                ) -> None:
    """End the phase: pre-training goes on to fine-tuning from its best weights at the
    fine-tuning rate; fine-tuning ends the training."""
    if state.phase == "pretrain":
        state.phase, state.bad_epochs = "finetune", 0
        model.load_state_dict(best_state)
        state.best_val = val_loss()
        for g in opt.param_groups:
            g["lr"] = cfg.finetune_lr
    else:
        state.phase = "done"


def train(data: Path, out: Path, cfg: TrainConfig, progress: bool = True,
          manifest_name: str | None = "kinematics") -> dict:
    """Train (or resume) and write `out`; returns the summary stored in the manifest."""
    from services.weights.manifest import update_entry

    torch.set_num_threads(cfg.threads)
    torch.manual_seed(cfg.seed)
    rng = np.random.default_rng(cfg.seed)
    seqs = load_dir(data, mask_insoles=cfg.mask_insoles)
    train_seqs, val_seqs = _split(seqs, cfg.val_fraction, cfg.seed)
    weights = stage_weights(train_seqs)

    model = KinematicsNet(cfg.hidden, cfg.layers, cfg.dropout)
    _normalisation(model, train_seqs)
    if cfg.init_from:
        _init_from(model, Path(cfg.init_from), cfg)
    opt = torch.optim.AdamW(model.parameters(), lr=cfg.lr, weight_decay=1e-4)
    state = TrainState()
    best_state = {k: v.clone() for k, v in model.state_dict().items()}
    ckpt = out.with_suffix(".ckpt")
    if ckpt.exists():
        state, best_state, rng = _resume(ckpt, cfg, model, opt)

    def save_ckpt() -> None:
        save_atomic({"config": asdict(cfg), "model": model.state_dict(),
                     "optimizer": opt.state_dict(), "state": asdict(state), "best": best_state,
                     "rng": rng, "torch_rng": torch.get_rng_state()}, ckpt)

    budget = cfg.minutes * 60.0
    frames = sum(s.x.shape[0] for s in train_seqs)
    t_start = time.monotonic() - state.elapsed_s
    last_ckpt = time.monotonic()
    model.train()
    while state.phase != "done":
        pre = state.phase == "pretrain"
        window = cfg.window if pre else cfg.finetune_window
        sampler = WindowSampler(train_seqs, window, rng)
        steps = max(1, (cfg.epoch_frames or frames) // (cfg.batch * window))
        bar = tqdm(range(steps), disable=not progress, leave=False,
                   desc=f"{state.phase} epoch {state.epoch + 1}")
        run = 0.0
        for _ in bar:
            loss = _optimise(model, opt, sampler, cfg, weights, pre)
            run = 0.98 * run + 0.02 * loss if run else loss
            bar.set_postfix(loss=f"{run:.4f}")
            if time.monotonic() - last_ckpt > cfg.checkpoint_minutes * 60:
                state.elapsed_s = time.monotonic() - t_start
                save_ckpt()
                last_ckpt = time.monotonic()
        state.epoch += 1
        val = validate(model, val_seqs, weights)
        state.elapsed_s = time.monotonic() - t_start
        _record(state, run, val, progress)
        if val["loss"] < state.best_val:
            state.best_val, state.bad_epochs = val["loss"], 0
            best_state = {k: v.clone() for k, v in model.state_dict().items()}
        else:
            state.bad_epochs += 1
        phase_epochs = sum(1 for h in state.history if h["phase"] == state.phase)
        over_time = state.elapsed_s > budget * (cfg.pretrain_share if pre else 1.0)
        if (state.bad_epochs >= cfg.patience or over_time
                or phase_epochs >= (cfg.pretrain_epochs if pre else cfg.finetune_epochs)):
            _next_phase(state, cfg, model, opt, best_state, lambda: validate(
                model, val_seqs, weights)["loss"])
        save_ckpt()
        last_ckpt = time.monotonic()

    model.load_state_dict(best_state)
    final = validate(model, val_seqs, weights)
    summary = _summary(data, out, cfg, (len(seqs), len(train_seqs), len(val_seqs)), frames,
                       state, final)
    summary["sha256"] = save_weights(model, cfg, out, summary)
    if manifest_name:
        update_entry(out.parent, manifest_name,
                     {k: v for k, v in summary.items() if k != "history"})
    return summary
