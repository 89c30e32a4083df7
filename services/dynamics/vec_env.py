"""Many environments stepped as one batch, spread over worker processes.

Generic over the environment: `VecEnv(factory, num_envs, num_workers)` calls the picklable
`factory(index) -> env` inside the workers (environment `index` of `num_envs`), where env has
the gym-like `reset() -> obs` and `step(action) -> (obs, reward, terminated, truncated, info)`
(info: a dict of numbers or arrays with the same keys and shapes every step), e.g.
`tracking.TrackingEnv`. Each worker holds a contiguous block of environments and steps them in turn;
one batched message goes each way per worker and step.

Auto-reset: an environment that terminates or truncates is reset at once in its worker; the
step returns the new episode's first observation in `obs` and the last one of the ended
episode in `final_obs` (for bootstrapping truncated episodes). An optional picklable
`reset_hook(env, index)` runs in the worker just before each auto-reset (curriculum, reference
choice, …).

Workers start with 'forkserver' (the default; modules in `preload` are imported once in the
fork server) or 'spawn'; each limits torch to one thread. `num_workers=0` runs everything in
this process, which on two cores is often as fast for a few environments.
"""

from __future__ import annotations

import contextlib
import multiprocessing as mp
import traceback
from collections.abc import Callable
from dataclasses import dataclass
from multiprocessing.connection import Connection
from typing import Any, Protocol

import numpy as np

DEFAULT_PRELOAD = ("services.dynamics.env",)
_JOIN_TIMEOUT_S = 10.0


class EpisodeEnv(Protocol):
    """What VecEnv needs of an environment."""

    def reset(self) -> np.ndarray: ...

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict]: ...


EnvFactory = Callable[[int], EpisodeEnv]
ResetHook = Callable[[Any, int], None]


@dataclass
class VecStep:
    """One batched step: obs (N, D) float32, reward (N,), terminated (N,), truncated (N,),
    final_obs (N, D) (equal to obs where no episode ended), info {key: (N, …)}."""

    obs: np.ndarray
    reward: np.ndarray
    terminated: np.ndarray
    truncated: np.ndarray
    final_obs: np.ndarray
    info: dict[str, np.ndarray]

    @property
    def done(self) -> np.ndarray:
        return self.terminated | self.truncated


class _Block:
    """A worker's environments (also used in-process with num_workers=0)."""

    def __init__(self, factory: EnvFactory, indices: list[int],
                 reset_hook: ResetHook | None, autoreset: bool) -> None:
        self.envs = [factory(i) for i in indices]
        self.indices = indices
        self.reset_hook = reset_hook
        self.autoreset = autoreset

    def reset(self) -> np.ndarray:
        return np.stack([np.asarray(e.reset(), dtype=np.float32) for e in self.envs])

    def step(self, actions: np.ndarray) -> tuple:
        n = len(self.envs)
        if actions.shape[0] != n:
            raise ValueError(f"got {actions.shape[0]} actions for {n} environments")
        obs, final, rew, term, trunc, infos = [], [], [], [], [], []
        for k, env in enumerate(self.envs):
            o, r, te, tr, info = env.step(actions[k])
            o = np.asarray(o, dtype=np.float32)
            final.append(o)
            if (te or tr) and self.autoreset:
                if self.reset_hook is not None:
                    self.reset_hook(env, self.indices[k])
                o = np.asarray(env.reset(), dtype=np.float32)
            obs.append(o)
            rew.append(r)
            term.append(te)
            trunc.append(tr)
            infos.append(info)
        info = {key: np.stack([np.asarray(i[key]) for i in infos]) for key in infos[0]}
        return (np.stack(obs), np.asarray(rew, dtype=np.float64), np.asarray(term, dtype=bool),
                np.asarray(trunc, dtype=bool), np.stack(final), info)

    def call(self, name: str, args: tuple, kwargs: dict) -> list:
        return [getattr(e, name)(*args, **kwargs) for e in self.envs]

    def get_attr(self, name: str) -> list:
        return [getattr(e, name) for e in self.envs]


def _worker(conn: Connection, factory: EnvFactory, indices: list[int],
            reset_hook: ResetHook | None, autoreset: bool) -> None:
    """Worker loop: build the block, then serve commands until 'close'."""
    try:
        import torch

        torch.set_num_threads(1)
    except ImportError:  # pragma: no cover - torch is a project dependency
        pass
    try:
        block = _Block(factory, indices, reset_hook, autoreset)
        conn.send(("ok", None))
    except Exception:  # reported to the parent, which raises
        conn.send(("error", traceback.format_exc()))
        conn.close()
        return
    while True:
        try:
            cmd, payload = conn.recv()
        except (EOFError, KeyboardInterrupt):
            break
        if cmd == "close":
            conn.send(("ok", None))
            break
        try:
            if cmd == "reset":
                out = block.reset()
            elif cmd == "step":
                out = block.step(payload)
            elif cmd == "call":
                out = block.call(*payload)
            elif cmd == "get_attr":
                out = block.get_attr(payload)
            else:
                raise ValueError(f"unknown command {cmd!r}")
            conn.send(("ok", out))
        except Exception:  # reported to the parent, which raises
            conn.send(("error", traceback.format_exc()))
    conn.close()


def split_indices(num_envs: int, num_workers: int) -> list[list[int]]:
    """Contiguous, nearly equal blocks of environment indices, one per worker."""
    if num_envs < 1:
        raise ValueError(f"num_envs={num_envs} must be >= 1")
    if num_workers < 1:
        raise ValueError(f"num_workers={num_workers} must be >= 1")
    k = min(num_workers, num_envs)
    out, start = [], 0
    for i in range(k):
        size = num_envs // k + (1 if i < num_envs % k else 0)
        out.append(list(range(start, start + size)))
        start += size
    return out


class VecEnv:
    """N environments behind one batched reset/step (see the module docstring)."""

    def __init__(self, factory: EnvFactory, num_envs: int, num_workers: int = 2, *,
                 start_method: str = "forkserver", reset_hook: ResetHook | None = None,
                 autoreset: bool = True, preload: tuple[str, ...] = DEFAULT_PRELOAD) -> None:
        if num_workers < 0:
            raise ValueError(f"num_workers={num_workers} must be >= 0")
        if start_method not in ("forkserver", "spawn"):
            raise ValueError(f"start_method={start_method!r}; use 'forkserver' or 'spawn' "
                             "(fork is unsafe with torch and MuJoCo threads)")
        self.num_envs = num_envs
        self.blocks = split_indices(num_envs, max(num_workers, 1))
        self._local: _Block | None = None
        self._conns: list[Connection] = []
        self._procs: list[mp.process.BaseProcess] = []
        self._closed = False
        if num_workers == 0:
            self._local = _Block(factory, self.blocks[0], reset_hook, autoreset)
            return
        ctx = mp.get_context(start_method)
        if start_method == "forkserver" and preload:
            ctx.set_forkserver_preload(list(preload))
        try:
            for idx in self.blocks:
                parent, child = ctx.Pipe()
                p = ctx.Process(target=_worker, args=(child, factory, idx, reset_hook, autoreset),
                                daemon=True, name=f"vecenv-{idx[0]}-{idx[-1]}")
                p.start()
                child.close()
                self._conns.append(parent)
                self._procs.append(p)
            self._gather()
        except BaseException:
            self.close()
            raise

    # -- plumbing ----------------------------------------------------------------------------

    def _gather(self) -> list:
        out, errors = [], []
        for i, conn in enumerate(self._conns):
            try:
                status, payload = conn.recv()
            except EOFError:
                status, payload = "error", f"worker {i} exited unexpectedly"
            if status == "error":
                errors.append(f"worker {i} (envs {self.blocks[i][0]}..{self.blocks[i][-1]}):\n"
                              f"{payload}")
            out.append(payload)
        if errors:
            raise RuntimeError("vec env worker failed:\n" + "\n".join(errors))
        return out

    def _broadcast(self, cmd: str, payloads: list | None = None, same: Any = None) -> list:
        if self._closed:
            raise RuntimeError("the VecEnv is closed")
        for i, conn in enumerate(self._conns):
            conn.send((cmd, payloads[i] if payloads is not None else same))
        return self._gather()

    # -- API ---------------------------------------------------------------------------------

    def reset(self) -> np.ndarray:
        """Reset every environment; observations (N, D) float32."""
        if self._local is not None:
            return self._local.reset()
        return np.concatenate(self._broadcast("reset"))

    def step(self, actions: np.ndarray) -> VecStep:
        """Step every environment with its row of `actions` (N, A)."""
        actions = np.asarray(actions)
        if actions.ndim < 1 or actions.shape[0] != self.num_envs:
            raise ValueError(f"actions has shape {actions.shape}; expected ({self.num_envs}, …)")
        if self._local is not None:
            parts = [self._local.step(actions)]
        else:
            parts = self._broadcast("step", [actions[b[0]:b[-1] + 1] for b in self.blocks])
        obs, rew, term, trunc, final, infos = zip(*parts, strict=True)
        info = {k: np.concatenate([i[k] for i in infos]) for k in infos[0]}
        return VecStep(np.concatenate(obs), np.concatenate(rew), np.concatenate(term),
                       np.concatenate(trunc), np.concatenate(final), info)

    def call(self, name: str, *args: Any, **kwargs: Any) -> list:
        """Call method `name` on every environment; the results in environment order."""
        if self._local is not None:
            return self._local.call(name, args, kwargs)
        return [r for part in self._broadcast("call", same=(name, args, kwargs)) for r in part]

    def get_attr(self, name: str) -> list:
        """Attribute `name` of every environment, in environment order."""
        if self._local is not None:
            return self._local.get_attr(name)
        return [r for part in self._broadcast("get_attr", same=name) for r in part]

    def close(self) -> None:
        """Stop the workers (idempotent)."""
        if self._closed:
            return
        self._closed = True
        for conn in self._conns:
            with contextlib.suppress(BrokenPipeError, OSError):
                conn.send(("close", None))
        for conn, p in zip(self._conns, self._procs, strict=False):
            try:
                if conn.poll(_JOIN_TIMEOUT_S):
                    conn.recv()
            except (EOFError, OSError):
                pass
            p.join(_JOIN_TIMEOUT_S)
            if p.is_alive():
                p.terminate()
                p.join(_JOIN_TIMEOUT_S)
            conn.close()

    def __enter__(self) -> VecEnv:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def __del__(self) -> None:  # pragma: no cover - best effort at interpreter exit
        with contextlib.suppress(Exception):
            self.close()
