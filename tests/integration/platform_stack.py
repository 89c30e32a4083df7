"""A real platform stack for the integration tests: API and Celery worker processes, in
production mode (PostgreSQL schema + Redis on this machine) or embedded mode (SQLite, the
app's own broker, blobs on disk), each in a private directory."""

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

import httpx
import pytest

from services.cli.client import GripClient
from services.settings import Settings

ROOT = Path(__file__).resolve().parents[2]
PG_ADMIN = "postgresql://postgres@127.0.0.1:5432/test"
REDIS = "redis://127.0.0.1:6379/13"
CLI = [sys.executable, "-m", "services.cli.platform"]
WEIGHTS_DIR = Path(os.environ.get("GRIP_WEIGHTS_DIR") or Settings().weights_dir)
# what a run that succeeds needs: the shipped checkpoints of the pipeline's networks
MISSING_WEIGHTS = [n for n in ("kinematics.pt", "dynamics.pt") if not (WEIGHTS_DIR / n).exists()]
needs_weights = pytest.mark.skipif(bool(MISSING_WEIGHTS),
                                   reason=f"no {', '.join(MISSING_WEIGHTS)} in {WEIGHTS_DIR}")
FAST = {  # short intervals so that recovery paths finish within a test
    "GRIP_HEARTBEAT_S": "0.5",
    "GRIP_HEARTBEAT_TIMEOUT_S": "5",
    "GRIP_WATCHDOG_INTERVAL_S": "2",
    "GRIP_SSE_POLL_S": "0.1",
    "GRIP_MAX_UPLOAD_MB": "3",
    "GRIP_RETRY_BACKOFF_S": "0.5",
}


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def ppid(pid: int) -> int:
    """The parent of process `pid` (Linux /proc)."""
    stat = Path(f"/proc/{pid}/stat").read_text()
    return int(stat.rsplit(")", 1)[1].split()[1])


def pid_of(worker_host: str) -> int:
    return int(worker_host.rpartition(":")[2])


@dataclass(frozen=True)
class Processed:
    """A session file uploaded to a stack, with its first run (succeeded) and its events."""

    session: dict
    run: dict
    events: list[tuple[str, dict]]


@dataclass
class Stack:
    mode: str
    base: Path
    env: dict[str, str]
    url: str
    db_url: str
    blob_root: Path
    schema: str | None = None
    key: str = ""
    other_key: str = ""
    procs: list[subprocess.Popen[bytes]] = field(default_factory=list)
    logs: list[Path] = field(default_factory=list)

    # ------------------------------------------------------------ processes

    def cli(self, *args: str, check: bool = True, extra_env: dict[str, str] | None = None,
            timeout: float = 120) -> subprocess.CompletedProcess[str]:
        env = {**self.env, **(extra_env or {})}
        done = subprocess.run([*CLI, *args], env=env, cwd=ROOT, capture_output=True,
                              text=True, timeout=timeout)
        if check and done.returncode != 0:
            raise AssertionError(f"grip {' '.join(args)} exited {done.returncode}:\n"
                                 f"{done.stdout}\n{done.stderr}")
        return done

    def spawn(self, name: str, *args: str) -> subprocess.Popen[bytes]:
        log = self.base / f"{name}-{len(self.logs)}.log"
        self.logs.append(log)
        with open(log, "wb") as out:
            proc = subprocess.Popen([*CLI, *args], env=self.env, cwd=ROOT, stdout=out,
                                    stderr=subprocess.STDOUT, start_new_session=True)
        self.procs.append(proc)
        return proc

    def start_worker(self) -> subprocess.Popen[bytes]:
        return self.spawn("worker", "worker", "--concurrency", "1", "--loglevel", "warning")

    def start(self) -> None:
        self.key = self.cli("admin", "create-key", "--email", "a@clinic-a.test",
                            "--org", "clinic-a").stdout.strip().splitlines()[-1]
        self.other_key = self.cli("admin", "create-key", "--email", "b@clinic-b.test",
                                  "--org", "clinic-b").stdout.strip().splitlines()[-1]
        port = self.url.rsplit(":", 1)[1]
        if self.mode == "embedded":  # the `make run` stack: API and its worker in one command
            self.spawn("serve", "serve", "--port", port, "--with-worker")
        else:
            self.spawn("serve", "serve", "--port", port)
            self.start_worker()
        self.wait_ready()

    def wait_ready(self, timeout: float = 90.0) -> None:
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            with contextlib.suppress(httpx.TransportError):
                if httpx.get(self.url + "/readyz", timeout=2).status_code == 200:
                    return
            for p in self.procs:
                if p.poll() is not None:
                    raise AssertionError(f"a stack process exited {p.returncode}:\n"
                                         + self.log_tail())
            time.sleep(0.2)
        raise AssertionError("the API did not become ready:\n" + self.log_tail())

    def log_tail(self, chars: int = 4000) -> str:
        return "\n".join(f"--- {p.name}\n{p.read_text(errors='replace')[-chars:]}"
                         for p in self.logs if p.exists())

    def stop(self) -> None:
        for p in reversed(self.procs):  # the whole group: a killed worker's beat lives on
            with contextlib.suppress(ProcessLookupError, PermissionError):
                os.killpg(p.pid, signal.SIGTERM)
        for p in reversed(self.procs):
            try:
                p.wait(timeout=30)
            except subprocess.TimeoutExpired:
                with contextlib.suppress(ProcessLookupError, PermissionError):
                    os.killpg(p.pid, signal.SIGKILL)
                p.wait()

    # ------------------------------------------------------------ clients and state

    def client(self, key: str | None = "") -> GripClient:
        return GripClient(self.url, self.key if key == "" else key)

    def blob_keys(self) -> list[str]:
        if not self.blob_root.exists():
            return []
        return sorted(p.relative_to(self.blob_root).as_posix()
                      for p in self.blob_root.rglob("*") if p.is_file())

    def worker_host(self, run_id: int) -> str | None:
        """The worker ('host:pid') holding or last holding the run (the API does not say)."""
        from services.store.db import reading
        from services.store.models import Run

        with reading(self.db_url) as db:
            return db.get(Run, run_id).worker_host

    def tmp_files(self) -> list[str]:
        tmp = self.base / "var" / "tmp"
        return sorted(p.name for p in tmp.iterdir()) if tmp.exists() else []


def production(base: Path) -> Stack:
    import psycopg

    schema = f"grip_it_{uuid.uuid4().hex[:10]}"
    with psycopg.connect(PG_ADMIN, autocommit=True) as conn:
        conn.execute(f'CREATE SCHEMA "{schema}"')
    db_url = f"{PG_ADMIN}?options=-csearch_path%3D{schema}"
    tag = uuid.uuid4().hex[:8]
    blob_root = base / "blobs"
    env = stack_env(base, {"GRIP_DATABASE_URL": db_url, "GRIP_BROKER_URL": REDIS,
                      "GRIP_BLOB_URL": blob_root.as_uri(),
                      "GRIP_QUEUE": f"grip-it-{tag}.runs",
                      "GRIP_RENDER_QUEUE": f"grip-it-{tag}.render",
                      "GRIP_MAINTENANCE_QUEUE": f"grip-it-{tag}.maintenance"})
    return Stack("production", base, env, env["GRIP_API_URL"], db_url, blob_root, schema)


def embedded(base: Path) -> Stack:
    env = stack_env(base, {})
    return Stack("embedded", base, env, env["GRIP_API_URL"],
                 f"sqlite:///{base / 'var' / 'grip.db'}", base / "var" / "blobs")


def stack_env(base: Path, extra: dict[str, str]) -> dict[str, str]:
    port = free_port()
    env = {k: v for k, v in os.environ.items() if not k.startswith("GRIP_")}
    if "GRIP_WEIGHTS_DIR" in os.environ:  # the shipped weights unless told otherwise
        env["GRIP_WEIGHTS_DIR"] = os.environ["GRIP_WEIGHTS_DIR"]
    env.update(FAST)
    env.update({"GRIP_VAR_DIR": str(base / "var"), "GRIP_PORT": str(port),
                "GRIP_API_URL": f"http://127.0.0.1:{port}", "PYTHONUNBUFFERED": "1",
                "C_FORCE_ROOT": "1"})
    env.update(extra)
    return env


def drop(stack: Stack) -> None:
    """Remove what a production stack left in PostgreSQL and Redis."""
    if stack.schema:
        import psycopg

        with psycopg.connect(PG_ADMIN, autocommit=True) as conn:
            conn.execute(f'DROP SCHEMA IF EXISTS "{stack.schema}" CASCADE')
    if stack.mode == "production":
        import redis

        r = redis.Redis.from_url(REDIS)
        for q in (stack.env["GRIP_QUEUE"], stack.env["GRIP_RENDER_QUEUE"],
                  stack.env["GRIP_MAINTENANCE_QUEUE"]):
            for k in r.scan_iter(f"*{q}*"):
                r.delete(k)
        r.close()
