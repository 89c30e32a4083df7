"""`grip bench chaos --trials N`: on a private embedded stack (`grip serve --with-worker`),
each trial uploads a session, waits for its run to reach a random stage (queued, kinematics,
dynamics, render), kills -9 a random process (the worker's pool process, the worker's parent,
or the API itself, which is then started again) and measures how long the run takes to
succeed. It prints the runs lost (failed or gone), stuck (not finished within the limit) and
the time to recover of each trial."""

from __future__ import annotations

import os
import random
import signal
import subprocess
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

import httpx
import numpy as np
import typer

from services.cli.bench_api import _wait_for_key
from services.cli.client import TERMINAL, GripClient
from services.cli.local_stack import CLI, children, clean_env, cmdline, free_port, fresh_copy

TARGETS = ("pool", "worker", "api")
STAGES = ("queued", "kinematics", "dynamics", "render")
RECOVER_LIMIT_S = 60.0
FAST = {"GRIP_HEARTBEAT_S": "0.5", "GRIP_HEARTBEAT_TIMEOUT_S": "5",
        "GRIP_WATCHDOG_INTERVAL_S": "2", "GRIP_PUBLISH_GRACE_S": "3",
        "GRIP_WORKER_TIMEOUT_S": "5", "GRIP_RENDER_SECONDS": "2"}


@dataclass
class Trial:
    target: str
    stage: str
    reached: str  # the stage the run was at when killed
    status: str  # the run's end state ("stuck": none within the limit)
    recover_s: float


class ChaosStack:
    """An embedded stack in `base`, whose API process this bench may kill and restart."""

    def __init__(self, base: Path) -> None:
        self.port = free_port()
        self.base, self.url = base, f"http://127.0.0.1:{self.port}"
        self.env = clean_env(**FAST, GRIP_VAR_DIR=str(base / "var"),
                             GRIP_PORT=str(self.port), PYTHONUNBUFFERED="1")
        self.proc: subprocess.Popen[bytes] | None = None
        self.key = ""

    def start(self) -> None:
        log = self.base / "serve.log"
        with open(log, "ab") as out:
            self.proc = subprocess.Popen([*CLI, "serve", "--with-worker"], env=self.env,
                                         stdout=out, stderr=subprocess.STDOUT,
                                         start_new_session=True)
        key = _wait_for_key(log, self.url, self.proc)
        self.key = self.key or key

    def stop(self) -> None:
        if self.proc is not None and self.proc.poll() is None:
            self.proc.terminate()
            try:
                self.proc.wait(timeout=60)
            except subprocess.TimeoutExpired:
                os.killpg(self.proc.pid, signal.SIGKILL)

    def worker_host(self, run_id: int) -> str | None:
        import sqlite3

        with sqlite3.connect(self.base / "var" / "grip.db", timeout=5) as conn:
            row = conn.execute("SELECT worker_host FROM runs WHERE id = ?", (run_id,)).fetchone()
        return row[0] if row else None

    def worker_parent(self) -> int | None:
        assert self.proc is not None
        return next((p for p in children(self.proc.pid)
                     if "services.cli.platform worker" in cmdline(p)), None)


def _at(run: dict) -> str | None:
    """The stage a run is at, in the terms of STAGES (None: it finished)."""
    if run["status"] == "queued":
        return "queued"
    if run["status"] == "running":
        return run["stage"] if run["stage"] in STAGES else "kinematics"
    return None


def _kill(stack: ChaosStack, target: str, run_id: int) -> bool:
    """kill -9 the target; False when there was nothing of it to kill."""
    if target == "api":
        assert stack.proc is not None
        stack.proc.kill()
        stack.proc.wait()
        stack.start()
        return True
    if target == "worker":
        pid = stack.worker_parent()
    else:
        host = stack.worker_host(run_id)
        pid = int(host.rpartition(":")[2]) if host else None
    if pid is None:
        return False
    os.kill(pid, signal.SIGKILL)
    return True


def trial(stack: ChaosStack, session: Path, rng: random.Random, n: int) -> Trial:
    target, stage = rng.choice(TARGETS), rng.choice(STAGES)
    with GripClient(stack.url, stack.key, timeout=30) as c:
        code, up = c.upload(fresh_copy(session, stack.base / f"trial-{n}.npz", f"chaos {n}"))
        if code != 201:
            raise RuntimeError(f"upload: {code} {up}")
        run_id = up["run"]["id"]
        order = STAGES.index(stage)
        while (at := _at(run := c.get(f"/runs/{run_id}"))) is not None and \
                STAGES.index(at) < order:
            time.sleep(0.01)
    reached = _at(run) or run["status"]
    if target == "pool" and reached == "queued":
        target = "worker"  # no pool process holds a queued run
    start = time.monotonic()
    killed = _kill(stack, target, run_id) if reached in STAGES else False
    deadline = start + RECOVER_LIMIT_S * 2
    status = "stuck"
    while time.monotonic() < deadline:
        try:
            with GripClient(stack.url, stack.key, timeout=10) as c:
                status = c.get(f"/runs/{run_id}")["status"]
        except (httpx.TransportError, RuntimeError):
            status = "stuck"
        if status in TERMINAL:
            break
        time.sleep(0.1)
    status = status if status in TERMINAL else "stuck"
    return Trial(target if killed else "none", stage, reached, status,
                 time.monotonic() - start)


def bench_chaos(trials: int = 20, seconds: float = 4.0, seed: int = 0) -> int:
    """Run the trials; returns the exit code (0: nothing lost or stuck, all recovered in
    time)."""
    from services.sensors.dataset import synthesize

    rng = random.Random(seed)
    with tempfile.TemporaryDirectory(prefix="grip-chaos-") as tmp:
        base = Path(tmp)
        session = synthesize(base / "data", sequences=1, seconds=seconds, seed=7, workers=1,
                             progress=False)[0]
        stack = ChaosStack(base)
        stack.start()
        results = []
        try:
            for n in range(trials):
                t = trial(stack, session, rng, n)
                results.append(t)
                typer.echo(f"trial {n + 1:2d}: kill {t.target:6s} at {t.reached:10s} -> "
                           f"{t.status} after {t.recover_s:5.1f} s")
        finally:
            stack.stop()
    lost = sum(t.status in ("failed", "cancelled") for t in results)
    stuck = sum(t.status == "stuck" for t in results)
    times = [t.recover_s for t in results if t.status == "succeeded"]
    slow = sum(t > RECOVER_LIMIT_S for t in times)
    typer.echo(f"{trials} trials: runs lost {lost}, runs stuck {stuck}; time to recover "
               f"median {np.median(times) if times else float('nan'):.1f} s, max "
               f"{max(times, default=float('nan')):.1f} s ({slow} over "
               f"{RECOVER_LIMIT_S:.0f} s)")
    return 0 if not (lost or stuck or slow) else 1
