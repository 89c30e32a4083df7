"""Inference: DynamicsNet drives the humanoid through a whole session, with fall recovery.

Fall recovery (DESIGN §1, §6): a history buffer holds the last second of KinematicsNet outputs
and simulated root positions. A fall is the root below β_z = 0.30 m *and* the discriminator's
probability that the last 10 frames look like real motion below β_φ = 0.7 (or a diverged
simulation). On a fall at frame t, with s = t − N: the root is reset to
p_sim(s) + Δp_kin(s..t) (the estimate's integrated root displacement), the pose to the FA
estimate, the root velocity has the contact foot's velocity subtracted, and the body is
lowered or lifted so its lowest foot point touches the floor (as the estimate's reference-state
init in training puts it; a 5 cm drop instead, measured on 40 unseen sessions, cost 3.8 % of
the frames simulated). Frames s+1..t, and any frames after the reset before a foot touches
down, are replaced by the cached estimate placed on that trajectory (horizontally; vertically
it stands on the floor on its contact frames, `_floor_offsets`) and marked `source` = 1
(recovered); simulated frames are 0.
During recovered frames torques are zero and the GRF and contact are the insoles' (without
insoles, `recovery_contact`: the feet the estimate holds still share the body weight).

A long session runs in windows (`rollout_windows`, windows.py): one humanoid and one
controller throughout, the reference and the QP's plan rebuilt per window, and the result
handed out in chunks once final (a recovery rewrites up to a second back, so that much is
held over into the next window). `rollout` is the single-window case of a whole reference.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

import numpy as np
import torch

from services.body import humanoid as hum
from services.body.skeleton import FOOT_JOINTS, KEY_JOINTS, Skeleton
from services.dynamics.amp import WINDOW, Discriminator, frame_features
from services.dynamics.contact_plan import ContactPlan, build_plan
from services.dynamics.env import BaseControl, HumanoidEnv, StepResult
from services.dynamics.policy import ActorCritic
from services.dynamics.reference import Reference
from services.dynamics.state_difference import SimState
from services.dynamics.wbc import WholeBodyController
from services.dynamics.wbc_config import ACTION_DIM, QP_BASE_VERSION, ZERO_RESIDUAL, WbcResidual
from services.dynamics.wbc_env import QP_BOUNDS, ResidualBounds, qp_start_state
from services.dynamics.windows import Span, Window, reference_windows
from services.motion.soles import sole_world

ROOT_KEY = KEY_JOINTS.index(0)
FOOT_KEYS = (KEY_JOINTS.index(FOOT_JOINTS[0]), KEY_JOINTS.index(FOOT_JOINTS[1]))


@dataclass(frozen=True)
class RecoveryConfig:
    buffer_s: float = 1.0
    min_root_height: float = 0.30  # β_z, m
    min_disc_prob: float = 0.70  # β_φ
    # frames after a reset until a foot touches down, at most settle_s, are part of the
    # recovery (else a recovery could add a false step)
    settle_s: float = 0.25


# no balance feedforward, no velocity lead: the base of checkpoints that predate both
_PLAIN = BaseControl(balance=False, velocity_lead=False)


# without insoles, a foot the estimate moves slower than this (horizontally) is taken to stand:
# walking swing feet move at 2-4 m/s, standing ones at ~0
STILL_FOOT_MPS = 0.3


def recovery_contact(ref: Reference, k: slice) -> np.ndarray:
    """Foot contact (n, 2) 0/1 of recovered frames k: the insoles', or without insoles the
    feet the estimate holds still (STILL_FOOT_MPS)."""
    if ref.has_insoles:
        return ref.insole_contact[k]
    feet = ref.key_vel[k][:, list(FOOT_KEYS), :2]
    return (np.linalg.norm(feet, axis=-1) < STILL_FOOT_MPS).astype(np.float64)


def _floor_offsets(heights: np.ndarray, contact: np.ndarray) -> np.ndarray:
    """Vertical shifts (n,) that put recovered frames on the floor: on a frame with a foot in
    contact its lowest sole point (heights (n, 2, 3) of motion.soles.sole_world's points above
    the terrain) goes onto the terrain; frames without contact get the shift interpolated
    between their neighbours (held at the ends; none when no frame has contact)."""
    low = heights.min(axis=(1, 2))
    on = contact.max(axis=1) > 0.5
    if not on.any():
        return np.zeros(low.shape[0])
    frames = np.arange(low.shape[0])
    return np.interp(frames, frames[on], -low[on])


class DynamicsNet:
    """The trained policy and discriminator; `zero_residual` gives the base alone. On the QP
    base (control.wbc) the policy's action is scaled by `qp_bounds` (wbc_env)."""

    def __init__(self, policy: ActorCritic, disc: Discriminator, zero_residual: bool = False,
                 name: str = "", control: BaseControl = _PLAIN,
                 qp_bounds: ResidualBounds = QP_BOUNDS) -> None:
        self.policy, self.disc = policy.eval(), disc.eval()
        self.zero_residual = zero_residual
        self.name = name
        # the base the residual acts around (as trained): HumanoidEnv.base_targets or the QP
        self.control = control
        self.qp_bounds = qp_bounds
        self._mlp = _NumpyActor(policy)

    @classmethod
    def load(cls, path: Path, zero_residual: bool = False,
             balance: bool | None = None, wbc: bool = False) -> DynamicsNet:
        """The checkpoint at path; `balance` None: as it was trained. zero_residual gives plain
        PD tracking (no velocity lead; no balance feedforward unless `balance`); with `wbc`
        the whole-body QP base alone (the checkpoint's discriminator judges falls)."""
        from services.weights.checkpoint import load_network

        ck = load_network(path, "dynamics")
        c = ck["policy_config"]
        policy = ActorCritic(c["obs_dim"], c["act_dim"], tuple(c["hidden"]), c["init_log_std"],
                             c["max_residual"], c.get("map_dim", 0), c.get("map_features", 16))
        policy.load_state_dict(ck["policy"])
        disc = Discriminator(tuple(ck["disc_config"]["hidden"]))
        disc.load_state_dict(ck["disc"])
        trained = BaseControl.from_dict(ck.get("controller", {}))
        if balance is None:
            balance = trained.balance and not zero_residual
        control = BaseControl(balance=bool(balance),
                              velocity_lead=trained.velocity_lead and not zero_residual,
                              wbc=trained.wbc or wbc)
        bounds = QP_BOUNDS
        if control.wbc and not zero_residual:
            if not trained.wbc or c["act_dim"] != ACTION_DIM:
                raise ValueError(f"{path} has no policy for the QP base; load it with "
                                 "zero_residual=True")
            if "residual_bounds" not in ck:
                raise ValueError(f"{path} is a QP-base policy without its residual_bounds")
            version = ck.get("train", {}).get("config", {}).get("qp_base_version")
            if version != QP_BASE_VERSION:  # a residual learned around another base
                raise ValueError(f"{path} was trained on QP base version {version}; this "
                                 f"controller is version {QP_BASE_VERSION}: train it on this "
                                 "base (warm start with --init-from) or load it with "
                                 "zero_residual=True")
            bounds = ResidualBounds.from_dict(ck["residual_bounds"])
        return cls(policy, disc, zero_residual, name=path.name, control=control,
                   qp_bounds=bounds)

    @torch.no_grad()
    def residual(self, obs: np.ndarray) -> np.ndarray:
        if self.zero_residual:
            return np.zeros(hum.NUM_HINGES)
        return self._mlp(obs)

    def qp_residual(self, obs: np.ndarray) -> WbcResidual:
        """The QP base's residual for observation `obs` (zero with zero_residual)."""
        if self.zero_residual:
            return ZERO_RESIDUAL
        return self.qp_bounds.residual(self._mlp(obs))

    @torch.no_grad()
    def real_probability(self, window: np.ndarray) -> float:
        return float(self.disc.probability(torch.as_tensor(window.reshape(1, -1)))[0])


class _NumpyActor:
    """The policy's deterministic residual (ActorCritic.mean_residual) in numpy: one frame at
    a time, torch's per-module overhead costs more than the arithmetic."""

    def __init__(self, policy: ActorCritic) -> None:
        def lin(m: torch.nn.Linear) -> tuple[np.ndarray, np.ndarray]:
            return m.weight.detach().numpy().T.copy(), m.bias.detach().numpy().copy()

        self.mean = policy.norm.mean.numpy().copy()
        self.inv_std = 1.0 / np.sqrt(policy.norm.var.numpy() + 1e-8)
        self.clip = policy.norm.clip
        self.map_dim = policy.map_dim
        self.encoder = lin(policy.map_encoder[0]) if policy.map_encoder is not None else None
        self.layers = [lin(m) for m in policy.actor if isinstance(m, torch.nn.Linear)]
        self.max_residual = policy.max_residual

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        z = np.clip((obs - self.mean) * self.inv_std, -self.clip, self.clip).astype(np.float32)
        if self.encoder is not None:
            w, b = self.encoder
            e = z[-self.map_dim:] @ w + b
            z = np.concatenate([z[:-self.map_dim], e / (1.0 + np.exp(-e))])
        for i, (w, b) in enumerate(self.layers):
            z = z @ w + b
            if i < len(self.layers) - 1:
                z = z / (1.0 + np.exp(-z))  # SiLU
        return (self.max_residual * np.clip(z, -1.0, 1.0)).astype(np.float64)


@lru_cache(maxsize=4)
def shipped_dynamics(base: str | None = None) -> DynamicsNet:
    """The DynamicsNet shipped in the weights directory (loaded once per process) on the base
    `base` (None: settings.dynamics_base): "qp", the QP-base lineage's residual policy
    (dynamics_qp.pt) on the whole-body QP; "policy", DynamicsNet on the PD balance base it
    was trained with (dynamics.pt)."""
    from services.settings import get_settings
    from services.weights.manifest import DYNAMICS_MODELS

    settings = get_settings()
    base = base or settings.dynamics_base
    if base not in DYNAMICS_MODELS:
        raise ValueError(f"dynamics base {base!r} is not 'qp' or 'policy'")
    return DynamicsNet.load(settings.weights_dir / f"{DYNAMICS_MODELS[base]}.pt",
                            wbc=base == "qp")


def _window(inputs: list[dict[str, np.ndarray]]) -> np.ndarray:
    """AMP features of consecutive states, flattened to one discriminator sample."""
    batch = {k: np.stack([d[k] for d in inputs]) for k in inputs[0]}
    return frame_features(**batch).reshape(-1)


# the RESULT's per-frame arrays (services.result.FRAME_FIELDS) and their trailing shapes
FRAME_SHAPES = {"root_pos": (3,), "joint_quat": (24, 4), "joint_pos": (24, 3),
                "torque": (23, 3), "grf": (2, 3), "contact": (2,), "source": ()}
Sink = Callable[[int, dict[str, np.ndarray]], None]


class _Recorder:
    """Result arrays of the frames [base, base + capacity), filled frame by frame (indexed by
    session frame); `emit` hands the finished ones to the sink as float32, converting the
    simulated frames' local rotations from their qpos in one batch, and keeps the rest."""

    def __init__(self, capacity: int, sink: Sink) -> None:
        self.a = {k: np.zeros((capacity, *shape)) for k, shape in FRAME_SHAPES.items()}
        self.qpos = np.zeros((capacity, hum.NQ))
        self.base = 0
        self.sink = sink

    def at(self, k: slice) -> slice:
        """Session frames k as rows of the buffers."""
        return slice(k.start - self.base, k.stop - self.base)

    def simulated(self, t: int, s: SimState) -> None:
        i = t - self.base
        if i >= self.qpos.shape[0]:  # a window longer than the first: room for it
            more = max(i + 1 - self.qpos.shape[0], self.qpos.shape[0] // 2)
            self.a = {k: np.concatenate([v, np.zeros((more, *v.shape[1:]))])
                      for k, v in self.a.items()}
            self.qpos = np.concatenate([self.qpos, np.zeros((more, hum.NQ))])
        self.qpos[i] = s.qpos
        self.a["root_pos"][i] = s.qpos[hum.QPOS_ROOT_POS]
        self.a["joint_pos"][i] = s.body_pos
        self.a["torque"][i] = s.torque.reshape(23, 3)
        self.a["grf"][i] = s.foot_force
        self.a["contact"][i] = s.foot_contact
        self.a["source"][i] = 0.0

    def recovered(self, k: slice) -> None:
        """Frames k hold the cached estimate (their arrays are written by the caller)."""
        self.a["source"][self.at(k)] = 1.0

    def emit(self, stop: int) -> None:
        """Frames [base, stop) are final: to the sink; the frames after them move up."""
        n = stop - self.base
        if n <= 0:
            return
        sim = self.a["source"][:n] == 0.0
        if sim.any():
            self.a["joint_quat"][:n][sim] = hum.qpos_to_pose(self.qpos[:n][sim])[0]
        self.sink(self.base, {k: v[:n].astype(np.float32) for k, v in self.a.items()})
        for v in (*self.a.values(), self.qpos):
            v[:-n] = v[n:].copy()
        self.base = stop


class Collect:
    """A sink that fills whole-session float32 arrays (`arrays`, by name; those it is given
    of the right shape are filled in place, the others made)."""

    def __init__(self, num_frames: int, arrays: dict[str, np.ndarray] | None = None) -> None:
        self.a = arrays if arrays is not None else {}
        for k, shape in FRAME_SHAPES.items():
            have = self.a.get(k)
            if have is None or have.shape != (num_frames, *shape) or have.dtype != np.float32:
                self.a[k] = np.zeros((num_frames, *shape), np.float32)

    def __call__(self, start: int, chunk: dict[str, np.ndarray]) -> None:
        for k, v in chunk.items():
            self.a[k][start : start + v.shape[0]] = v


class _Driver:
    """The humanoid under one DynamicsNet: the PD base with the policy's hinge residual, or
    the whole-body QP (with its plan, prepared once per window) and the policy's task-target
    residual. Frames are session frames; `use` moves it onto the next window's reference."""

    def __init__(self, first: Window, net: DynamicsNet, env: HumanoidEnv | None) -> None:
        ref = first.ref
        self.net = net
        self.wbc: WholeBodyController | None = None
        if net.control.wbc:
            self.env = env or HumanoidEnv(ref.height_m, ref.mass_kg, actuation="motor",
                                          rigid_sole=True)
            if abs(ref.fps - 1.0 / self.env.control_dt) > 1e-6:  # plan frames = control steps
                raise ValueError(f"reference {ref.name!r} is at {ref.fps} fps; the QP base "
                                 f"steps at {1.0 / self.env.control_dt:g} Hz")
            self.wbc = WholeBodyController(self.env.model, self.env.data, self.env.spec,
                                           control_dt=self.env.control_dt)
        else:
            self.env = env or HumanoidEnv(ref.height_m, ref.mass_kg)
        self.plan: ContactPlan | None = None
        self.use(first)

    def use(self, win: Window) -> None:
        """Track window `win` from here on; the humanoid and the controller's contact and
        foothold history carry on (only the plan-derived paths are rebuilt)."""
        self.win, self.ref, self.lo = win, win.ref, win.span.lo
        if self.wbc is None:
            return
        plan = build_plan(self.ref)
        # the balanced CoM path, once per window, outside the solves
        self.wbc.prepare(plan, keep_history=self.plan is not None)
        self.plan = plan

    def release(self) -> None:
        """Let go of the window's reference (until `use` gives the next)."""
        del self.win, self.ref

    def start(self) -> SimState:
        if self.wbc is None:
            return self.env.reset(self.ref, 0)
        # the plan's frame: the estimate's, not a truth the reference carries; the targets
        # re-anchored where it stands, as a training episode starts (wbc_env)
        return self.put(0, *qp_start_state(self.ref, 0), on_floor=True)

    def step(self, t: int) -> StepResult:
        """One control step reaching frame t."""
        ref, net, env, i = self.ref, self.net, self.env, t - self.lo
        if self.wbc is None:
            obs = env.observation(ref, i)
            return env.step(env.base_targets(ref, i, net.control) + net.residual(obs))
        wbc, plan = self.wbc, self.plan
        r = ZERO_RESIDUAL if net.zero_residual else net.qp_residual(env.observation(ref, i))
        return env.step_wbc(lambda: wbc.command(plan, i, r))

    def put(self, t: int, qpos: np.ndarray, qvel: np.ndarray, on_floor: bool) -> SimState:
        """The humanoid put at (qpos, qvel) on frame t; the QP's targets re-anchored there."""
        state = self.env.reset(None, qpos=qpos, qvel=qvel, on_floor=on_floor)
        if self.wbc is not None:
            self.wbc.reset(self.plan, t - self.lo)
        return state

    def stats(self) -> dict[str, np.ndarray]:
        if self.wbc is None:
            return {}
        return {"qp_fallbacks_per_1000": np.array(self.wbc.stats.fallbacks_per_1000),
                # building + solving the QPs
                "qp_control_s": np.array(self.wbc.stats.solve_s)}


def _place_estimate(rec: _Recorder, win: Window, skel: Skeleton, env: HumanoidEnv,
                    k: slice, anchor: int) -> None:
    """Frames k become the cached estimate, on the path continuing from frame anchor
    horizontally and standing on the floor (`_floor_offsets`)."""
    ref, j, r = win.ref, win.local(k), rec.at(k)
    contact = recovery_contact(ref, j)
    est_root = ref.est_root_pos  # integrated estimate: only its displacements are used
    a = anchor - win.span.lo
    root = rec.a["root_pos"][anchor - rec.base] - est_root[a] + est_root[j]
    pos, glob = skel.fk(ref.local_quat[j], root)
    soles = sole_world(skel, pos, glob)
    dz = _floor_offsets(soles[..., 2] - env.terrain.height_at(soles[..., :2]), contact)
    root[:, 2] += dz
    pos[..., 2] += dz[:, None]
    rec.a["root_pos"][r] = root
    rec.a["joint_quat"][r] = ref.local_quat[j]
    rec.a["joint_pos"][r] = pos
    rec.a["torque"][r] = 0.0
    rec.a["grf"][r] = 0.0
    rec.a["contact"][r] = contact
    if ref.has_insoles:
        rec.a["grf"][r, :, 2] = ref.insole_grf[j]
    else:  # the weight shared by the feet taken to stand
        n = contact.sum(axis=1, keepdims=True)
        weight = ref.mass_kg * 9.81
        rec.a["grf"][r, :, 2] = np.where(n > 0, contact * weight / np.maximum(n, 1), 0.0)
    rec.recovered(k)


def _recovery_state(ref: Reference, root_pos: np.ndarray, t: int
                    ) -> tuple[np.ndarray, np.ndarray]:
    """(qpos, qvel) after a fall at frame t of `ref`: the estimate's pose on `root_pos`, its
    velocity less the contact foot's (the contact foot stays put)."""
    qpos = hum.pose_to_qpos(ref.local_quat[t], root_pos)
    qvel = ref.est_qvel[t].copy()
    stance = recovery_contact(ref, slice(t, t + 1))[0] > 0.5
    if stance.any():
        foot = ref.key_vel[t, [FOOT_KEYS[i] for i in np.flatnonzero(stance)]].mean(axis=0)
        qvel[hum.QVEL_ROOT_LIN] -= foot
    return qpos, qvel


def _knocked_down(state: SimState) -> tuple[np.ndarray, np.ndarray]:
    """(qpos, qvel) of the humanoid lying face down, pelvis on the floor (tests)."""
    q = state.qpos.copy()
    q[2] = 0.15
    q[hum.QPOS_ROOT_QUAT] = [np.sqrt(0.5), 0.0, np.sqrt(0.5), 0.0]
    return q, np.zeros(hum.NV)


def _amp(state: SimState) -> dict[str, np.ndarray]:
    return {k: np.array(v) for k, v in state.amp_inputs().items()}


def rollout(ref: Reference, net: DynamicsNet, cfg: RecoveryConfig | None = None,
            env: HumanoidEnv | None = None, force_fall_at: int | None = None,
            progress: Callable[[float], None] | None = None,
            layout: list[Span] | None = None) -> dict[str, np.ndarray]:
    """Simulate the whole reference; returns the RESULT arrays (float32) plus `fps`.

    `force_fall_at` knocks the humanoid down at that frame (tests of the recovery path);
    `progress(fraction)` is called about once a simulated second. `layout` simulates it in
    those windows (`windows.spans`); by default in one.
    """
    T = ref.num_frames
    layout = layout or [Span(0, 0, T, T)]
    sink = Collect(T)
    out = rollout_windows(reference_windows(ref, layout), T, net, sink, cfg, env,
                          force_fall_at, progress)
    return {**sink.a, **out}


def rollout_windows(windows: Iterable[Window], num_frames: int, net: DynamicsNet, sink: Sink,
                    cfg: RecoveryConfig | None = None, env: HumanoidEnv | None = None,
                    force_fall_at: int | None = None,
                    progress: Callable[[float], None] | None = None) -> dict[str, np.ndarray]:
    """Simulate a session of `num_frames` window by window (`windows`, in order, their spans
    tiling the frames), one humanoid throughout. The RESULT's per-frame arrays go to
    `sink(first frame, arrays)` as float32 chunks, in order, once final (a recovery rewrites
    up to a second back); returns `fps` and the controller's statistics."""
    cfg = cfg or RecoveryConfig()
    it = iter(windows)
    win = next(it)
    fps = win.ref.fps  # only scalars of the first window are kept: its arrays go with it
    drive = _Driver(win, net, env)
    skel = Skeleton(win.ref.height_m)
    T = num_frames
    N = max(1, int(round(cfg.buffer_s * fps)))
    span = win.span
    rec = _Recorder(span.stop if span.stop == T else span.stop + N, sink)
    state = drive.start()
    rec.simulated(0, state)
    # AMP inputs of the last WINDOW states; featurised only when the root is low enough for
    # the discriminator to matter.
    recent = [_amp(state)] * WINDOW
    settle = max(1, int(round(cfg.settle_s * fps)))
    settle_until = 0  # after a reset, frames before this one with no foot contact: recovered
    while True:
        if span.start < span.stop and span.lo > span.start - min(span.start, N):
            raise ValueError(f"window {span} keeps fewer than the {N} frames a recovery "
                             "rewrites before its first")
        for t in range(max(1, span.start), span.stop):
            if progress is not None and t % N == 0:
                progress(t / T)
            res = drive.step(t)
            state = res.state
            if force_fall_at is not None and t == force_fall_at:
                state = drive.put(t, *_knocked_down(state), on_floor=False)
            rec.simulated(t, state)
            recent = [*recent[1:], _amp(state)]
            if settle_until > t:  # after a reset, until a foot touches down: still recovering
                if state.foot_contact.any():
                    settle_until = 0
                else:
                    _place_estimate(rec, win, skel, drive.env, slice(t, t + 1), t - 1)
                    continue
            fallen = res.unstable or (
                state.root_height < cfg.min_root_height
                and net.real_probability(_window(recent)) < cfg.min_disc_prob)
            if not fallen:
                continue
            s = max(0, t - N)
            _place_estimate(rec, win, skel, drive.env, slice(s + 1, t + 1), s)
            root = rec.a["root_pos"][t - rec.base]
            state = drive.put(t, *_recovery_state(win.ref, root, t - span.lo), on_floor=True)
            settle_until = t + 1 + settle
            recent = [_amp(state)] * WINDOW
        # the next window's reference holds the frames a recovery can still rewrite: this
        # window's is let go before that one is built
        del win
        drive.release()
        win = next(it, None)
        if win is None:
            break
        if win.span.start != span.stop:
            raise ValueError(f"window {win.span} does not follow {span}")
        rec.emit(max(rec.base, span.stop - N))  # the frames a recovery can rewrite stay
        span = win.span
        drive.use(win)
    if span.stop != T:
        raise ValueError(f"the windows end at frame {span.stop}, the session at {T}")
    rec.emit(T)
    out = {"fps": np.array(fps)}
    out.update(drive.stats())
    return out
