"""`grip bench scale`: sessions processed per minute by 1, 2, … workers on the production stack
(PostgreSQL, Redis, blobs on files), each worker a process of its own as a Kubernetes pod is.

For each worker count: a private PostgreSQL schema and Redis queues, the API and the workers
started, N different 60 s sessions uploaded at once, and the time until the last run's results
are stored (the run handed to the render queue: no preview is rendered). Each run must be
processed exactly once: claimed once (attempt 1), none left behind.
"""

from __future__ import annotations

import contextlib
import os
import signal
import socket
import subprocess
import sys
import time
import uuid
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

READY_TIMEOUT_S = 120.0
POLL_S = 0.25
CLI = [sys.executable, "-m", "services.cli.platform"]


@dataclass
class BenchStack:
    """One stack of the benchmark: its environment and processes."""

    base: Path
    admin_url: str
    broker_url: str
    tag: str = field(default_factory=lambda: uuid.uuid4().hex[:10])
    procs: list[subprocess.Popen[bytes]] = field(default_factory=list)

    @property
    def schema(self) -> str:
        return f"grip_bench_{self.tag}"

    @property
    def db_url(self) -> str:
        sep = "&" if "?" in self.admin_url else "?"
        return f"{self.admin_url}{sep}options=-csearch_path%3D{self.schema}"

    def env(self, port: int) -> dict[str, str]:
        env = {k: v for k, v in os.environ.items()
               if not k.startswith("GRIP_") or k == "GRIP_WEIGHTS_DIR"}
        env.update({"GRIP_VAR_DIR": str(self.base / "var"), "GRIP_PORT": str(port),
                    "GRIP_DATABASE_URL": self.db_url, "GRIP_BROKER_URL": self.broker_url,
                    "GRIP_BLOB_URL": (self.base / "blobs").as_uri(),
                    "GRIP_QUEUE": f"grip-bench-{self.tag}.runs",
                    "GRIP_RENDER_QUEUE": f"grip-bench-{self.tag}.render",
                    "GRIP_MAINTENANCE_QUEUE": f"grip-bench-{self.tag}.maintenance",
                    "PYTHONUNBUFFERED": "1"})
        return env

    def spawn(self, env: dict[str, str], name: str, *args: str) -> None:
        with open(self.base / f"{name}-{len(self.procs)}.log", "wb") as log:
            self.procs.append(subprocess.Popen([*CLI, *args], env=env, stdout=log,
                                               stderr=subprocess.STDOUT,
                                               start_new_session=True))

    def stop(self) -> None:
        for p in self.procs:
            with contextlib.suppress(ProcessLookupError, PermissionError):
                os.killpg(p.pid, signal.SIGTERM)
        for p in self.procs:
            try:
                p.wait(timeout=30)
            except subprocess.TimeoutExpired:
                with contextlib.suppress(ProcessLookupError, PermissionError):
                    os.killpg(p.pid, signal.SIGKILL)
                p.wait()

    def logs(self, chars: int = 3000) -> str:
        return "\n".join(f"--- {p.name}\n{p.read_text(errors='replace')[-chars:]}"
                         for p in sorted(self.base.glob("*.log")))


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def _sql(url: str, statement: str) -> None:
    import psycopg

    with psycopg.connect(url.replace("postgresql+psycopg://", "postgresql://"),
                         autocommit=True) as conn:
        conn.execute(statement)


def _wait_ready(url: str, stack: BenchStack) -> None:
    import httpx

    deadline = time.monotonic() + READY_TIMEOUT_S
    while time.monotonic() < deadline:
        with contextlib.suppress(httpx.TransportError):
            if httpx.get(url + "/readyz", timeout=2).status_code == 200:
                return
        if any(p.poll() is not None for p in stack.procs):
            raise RuntimeError("a stack process exited:\n" + stack.logs())
        time.sleep(0.2)
    raise RuntimeError("the API did not become ready:\n" + stack.logs())


def _run_states(db_url: str, ids: list[int]) -> dict[int, tuple[str, str | None, int, str]]:
    """{run id: (status, stage, attempt, worker host)} read from the stack's database."""
    from sqlalchemy import select

    from services.store.db import reading
    from services.store.models import Run

    with reading(db_url) as db:
        rows = db.execute(select(Run.id, Run.status, Run.stage, Run.attempt, Run.worker_host)
                          .where(Run.id.in_(ids))).all()
    return {r[0]: (r[1], r[2], r[3], r[4] or "") for r in rows}


def measure(workers: int, sessions: list[Path], base: Path, admin_url: str, broker_url: str,
            timeout_s: float) -> dict[str, Any]:
    """Throughput of `workers` worker processes on `sessions`, on a stack of its own."""
    from services.cli.client import GripClient

    stack = BenchStack(base.resolve(), admin_url, broker_url)
    base.mkdir(parents=True, exist_ok=True)
    _sql(admin_url, f'CREATE SCHEMA "{stack.schema}"')
    port = _free_port()
    env = stack.env(port)
    url = f"http://127.0.0.1:{port}"
    try:
        key = subprocess.run([*CLI, "admin", "create-key", "--email", "bench@clinic.test",
                              "--org", f"bench-{stack.tag}"], env=env, capture_output=True,
                             text=True, check=True, timeout=120).stdout.strip().splitlines()[-1]
        stack.spawn(env, "serve", "serve", "--port", str(port))
        for _ in range(workers):
            stack.spawn(env, "worker", "worker", "--concurrency", "1", "--no-beat",
                        "--queues", "runs", "--loglevel", "warning")
        _wait_ready(url, stack)
        time.sleep(5.0)  # the workers load their models before the clock starts
        with GripClient(url, key) as client:
            t0 = time.perf_counter()
            ids = [client.upload(p, {"subject_code": f"S{i}"})[1]["run"]["id"]
                   for i, p in enumerate(sessions)]
        uploaded = time.perf_counter() - t0
        done: dict[int, float] = {}
        held_by: dict[int, str] = {}  # the worker seen processing each run (cleared later)
        while len(done) < len(ids):
            if time.perf_counter() - t0 > timeout_s:
                raise RuntimeError(f"{len(ids) - len(done)} of {len(ids)} runs not processed "
                                   f"within {timeout_s:.0f} s:\n" + stack.logs())
            for rid, (status, stage, _, host) in _run_states(stack.db_url, ids).items():
                if host:
                    held_by.setdefault(rid, host)
                if rid not in done and (stage == "render"
                                        or status not in ("queued", "running")):
                    done[rid] = time.perf_counter() - t0
            time.sleep(POLL_S)
        states = _run_states(stack.db_url, ids)
    finally:
        stack.stop()
        _cleanup(stack)
    makespan = max(done.values())
    return {"workers": workers, "sessions": len(ids), "upload_s": round(uploaded, 2),
            "makespan_s": round(makespan, 2),
            "sessions_per_min": round(60.0 * len(ids) / makespan, 2),
            "processed": sum(s[1] == "render" for s in states.values()),
            "failed": sum(s[0] == "failed" for s in states.values()),
            "claimed_more_than_once": sum(s[2] != 1 for s in states.values()),
            "worker_processes_used": len(set(held_by.values())),
            "load_average_after": round(os.getloadavg()[0], 2)}


def _cleanup(stack: BenchStack) -> None:
    """Drop the stack's schema and queues."""
    import redis

    with contextlib.suppress(Exception):
        _sql(stack.admin_url, f'DROP SCHEMA IF EXISTS "{stack.schema}" CASCADE')
    with contextlib.suppress(Exception):
        r = redis.Redis.from_url(stack.broker_url)
        queues = [f"grip-bench-{stack.tag}.{q}" for q in ("runs", "render", "maintenance")]
        r.delete(*queues, *(f"_kombu.{kind}.{q}" for q in queues
                            for kind in ("binding", "binding_permanent")))


def bench(workers: list[int], sessions: int, work: Path, admin_url: str, broker_url: str,
          timeout_s: float = 1800.0) -> dict[str, Any]:
    """Every worker count in turn, on the same `sessions` different 60 s sessions."""
    from services.sensors.dataset import synthesize

    if not workers or any(w < 1 for w in workers) or sessions < 1:
        raise ValueError(f"workers {workers}, sessions {sessions}: give whole numbers >= 1")
    load = os.getloadavg()[0]
    files = synthesize(work / "sessions", sequences=sessions, seconds=60.0, seed=19,
                       workers=1, progress=False)
    rows = [measure(w, files, work / f"stack-{w}", admin_url, broker_url, timeout_s)
            for w in workers]
    for r in rows:
        r["speedup_vs_first"] = round(r["sessions_per_min"] / rows[0]["sessions_per_min"], 2)
    return {"cpus": os.cpu_count(), "load_average_before": round(load, 2), "rows": rows}
