"""A platform stack on this machine, for the benches (`grip bench scale|chaos|api`) and the
integration and reliability tests: its environment (the caller's, less its GRIP_* settings),
its API and worker processes (each in a process group of its own, logging to a file), the
PostgreSQL schema and Redis queues of a production-mode stack, the processes found from
/proc (Linux), and session files with new bytes."""

from __future__ import annotations

import contextlib
import os
import signal
import socket
import subprocess
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

CLI = [sys.executable, "-m", "services.cli.platform"]
POLL_S = 0.2


def free_port() -> int:
    """A TCP port on 127.0.0.1 that nothing listens on now."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def clean_env(**settings: str) -> dict[str, str]:
    """This process's environment without its GRIP_* settings (the shipped weights unless
    GRIP_WEIGHTS_DIR names others), plus `settings`."""
    env = {k: v for k, v in os.environ.items()
           if not k.startswith("GRIP_") or k == "GRIP_WEIGHTS_DIR"}
    env.update(settings)
    return env


@dataclass
class Processes:
    """The processes of one stack: `grip …` commands started with `env` in `cwd`, each
    logging to `base`/<name>-<n>.log."""

    base: Path
    env: dict[str, str]
    cwd: Path | None = None
    procs: list[subprocess.Popen[bytes]] = field(default_factory=list)
    logs: list[Path] = field(default_factory=list)

    def spawn(self, name: str, *args: str) -> subprocess.Popen[bytes]:
        """Start `grip args…` in a process group of its own."""
        log = self.base / f"{name}-{len(self.logs)}.log"
        self.logs.append(log)
        with open(log, "wb") as out:
            proc = subprocess.Popen([*CLI, *args], env=self.env, cwd=self.cwd, stdout=out,
                                    stderr=subprocess.STDOUT, start_new_session=True)
        self.procs.append(proc)
        return proc

    def wait_ready(self, url: str, timeout: float = 90.0) -> None:
        """Until `url`/readyz answers 200; fails with the logs when a process exits first
        or `timeout` passes."""
        import httpx

        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            with contextlib.suppress(httpx.TransportError):
                if httpx.get(url + "/readyz", timeout=2).status_code == 200:
                    return
            for p in self.procs:
                if p.poll() is not None:
                    raise RuntimeError(f"a stack process exited {p.returncode}:\n"
                                       + self.log_tail())
            time.sleep(POLL_S)
        raise RuntimeError("the API did not become ready:\n" + self.log_tail())

    def log_tail(self, chars: int = 4000) -> str:
        return "\n".join(f"--- {p.name}\n{p.read_text(errors='replace')[-chars:]}"
                         for p in self.logs if p.exists())

    def stop(self) -> None:
        """SIGTERM to every process group, newest first (a killed worker's beat lives on in
        its group); SIGKILL to those still there after 30 s."""
        for p in reversed(self.procs):
            with contextlib.suppress(ProcessLookupError, PermissionError):
                os.killpg(p.pid, signal.SIGTERM)
        for p in reversed(self.procs):
            try:
                p.wait(timeout=30)
            except subprocess.TimeoutExpired:
                with contextlib.suppress(ProcessLookupError, PermissionError):
                    os.killpg(p.pid, signal.SIGKILL)
                p.wait()


# ---------------------------------------------------------------- production mode


def _pg(url: str) -> str:
    return url.replace("postgresql+psycopg://", "postgresql://")


def create_schema(admin_url: str, schema: str) -> str:
    """Create PostgreSQL `schema`; returns the database URL whose search path is it."""
    import psycopg

    with psycopg.connect(_pg(admin_url), autocommit=True) as conn:
        conn.execute(f'CREATE SCHEMA "{schema}"')
    sep = "&" if "?" in admin_url else "?"
    return f"{admin_url}{sep}options=-csearch_path%3D{schema}"


def drop_schema(admin_url: str, schema: str) -> None:
    import psycopg

    with psycopg.connect(_pg(admin_url), autocommit=True) as conn:
        conn.execute(f'DROP SCHEMA IF EXISTS "{schema}" CASCADE')


def queue_settings(prefix: str) -> dict[str, str]:
    """The GRIP_*_QUEUE settings of a stack whose Redis queues are its own (`prefix`.runs…)."""
    return {"GRIP_QUEUE": f"{prefix}.runs", "GRIP_RENDER_QUEUE": f"{prefix}.render",
            "GRIP_MAINTENANCE_QUEUE": f"{prefix}.maintenance"}


def drop_queues(broker_url: str, queues: list[str]) -> None:
    """Delete every Redis key that names one of `queues` (the lists and kombu's bindings)."""
    import redis

    r = redis.Redis.from_url(broker_url)
    try:
        for q in queues:
            for k in r.scan_iter(f"*{q}*"):
                r.delete(k)
    finally:
        r.close()


# ---------------------------------------------------------------- processes and sessions


def stat(pid: int) -> tuple[int, int] | None:
    """(parent pid, process group) of `pid`; None when it is gone."""
    try:
        fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    except (FileNotFoundError, ProcessLookupError):
        return None
    return int(fields[1]), int(fields[2])


def cmdline(pid: int) -> str:
    """The command line of `pid`, its arguments joined by spaces ("" when it is gone)."""
    try:
        return Path(f"/proc/{pid}/cmdline").read_bytes().replace(b"\0", b" ").decode()
    except (FileNotFoundError, ProcessLookupError):
        return ""


def pids() -> list[int]:
    return [int(p.name) for p in Path("/proc").iterdir() if p.name.isdigit()]


def children(pid: int) -> list[int]:
    return [p for p in pids() if (st := stat(p)) is not None and st[0] == pid]


def fresh_copy(src: Path, dest: Path, tag: str) -> Path:
    """`src` with different bytes (its notes set to `tag`): a new session, not one the
    platform deduplicates by its sha256."""
    import json

    import numpy as np

    with np.load(src, allow_pickle=False) as z:
        arrays = {k: z[k] for k in z.files}
    meta = json.loads(str(arrays["meta"]))
    meta["notes"] = tag
    arrays["meta"] = np.array(json.dumps(meta))
    np.savez_compressed(dest, **arrays)
    return dest
