"""A real platform stack for the integration tests: API and Celery worker processes, in
production mode (PostgreSQL schema + Redis on this machine) or embedded mode (SQLite, the
app's own broker, blobs on disk), each in a private directory."""

from __future__ import annotations

import contextlib
import os
import subprocess
import uuid
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import pytest

from services.cli.client import GripClient
from services.cli.local_stack import (
    CLI,
    Processes,
    clean_env,
    create_schema,
    drop_queues,
    drop_schema,
    free_port,
    queue_settings,
    stat,
)
from services.settings import Settings

ROOT = Path(__file__).resolve().parents[2]
PG_ADMIN = "postgresql://postgres@127.0.0.1:5432/test"
REDIS = "redis://127.0.0.1:6379/13"
WEIGHTS_DIR = Path(os.environ.get("GRIP_WEIGHTS_DIR") or Settings().weights_dir)
# what a run that succeeds needs: the shipped checkpoints of the pipeline's networks
MISSING_WEIGHTS = [n for n in ("kinematics.pt", "dynamics.pt", "dynamics_qp.pt")
                   if not (WEIGHTS_DIR / n).exists()]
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


def ppid(pid: int) -> int:
    """The parent of process `pid` (Linux /proc)."""
    st = stat(pid)
    if st is None:
        raise ProcessLookupError(pid)
    return st[0]


def pid_of(worker_host: str) -> int:
    return int(worker_host.rpartition(":")[2])


@dataclass(frozen=True)
class Processed:
    """A session file uploaded to a stack, with its first run (succeeded) and its events."""

    session: dict
    run: dict
    events: list[tuple[str, dict]]


@dataclass
class Stack(Processes):
    """A stack's processes (services.cli.local_stack.Processes) and what the tests ask of it."""

    mode: str = "embedded"
    url: str = ""
    db_url: str = ""
    blob_root: Path = Path()
    schema: str | None = None
    key: str = ""
    other_key: str = ""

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

    def wait_ready(self, url: str = "", timeout: float = 90.0) -> None:
        super().wait_ready(url or self.url, timeout)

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
    schema = f"grip_it_{uuid.uuid4().hex[:10]}"
    db_url = create_schema(PG_ADMIN, schema)
    blob_root = base / "blobs"
    env = stack_env(base, {"GRIP_DATABASE_URL": db_url, "GRIP_BROKER_URL": REDIS,
                           "GRIP_BLOB_URL": blob_root.as_uri(),
                           **queue_settings(f"grip-it-{uuid.uuid4().hex[:8]}")})
    return Stack(base, env, ROOT, mode="production", url=env["GRIP_API_URL"], db_url=db_url,
                 blob_root=blob_root, schema=schema)


def embedded(base: Path) -> Stack:
    env = stack_env(base, {})
    return Stack(base, env, ROOT, mode="embedded", url=env["GRIP_API_URL"],
                 db_url=f"sqlite:///{base / 'var' / 'grip.db'}", blob_root=base / "var" / "blobs")


def stack_env(base: Path, extra: dict[str, str]) -> dict[str, str]:
    port = free_port()
    env = clean_env(**FAST)
    env.update({"GRIP_VAR_DIR": str(base / "var"), "GRIP_PORT": str(port),
                "GRIP_API_URL": f"http://127.0.0.1:{port}", "PYTHONUNBUFFERED": "1",
                "C_FORCE_ROOT": "1"})
    env.update(extra)
    return env


def drop(stack: Stack) -> None:
    """Remove what a production stack left in PostgreSQL and Redis."""
    if stack.schema:
        drop_schema(PG_ADMIN, stack.schema)
    if stack.mode == "production":
        drop_queues(REDIS, [stack.env[k] for k in queue_settings("")])


@contextlib.contextmanager
def running(stack: Stack, settings: dict[str, str] | None = None) -> Iterator[Stack]:
    """The stack started (with `settings` on top of its environment), and stopped and dropped
    afterwards: a fixture's body."""
    stack.env.update(settings or {})
    try:
        stack.start()
        yield stack
    finally:
        stack.stop()
        drop(stack)
