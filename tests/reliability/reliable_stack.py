"""Helpers of the reliability suite: the settings of its embedded stack, the stack's processes
found from /proc (Linux, with services.cli.local_stack), and waiting on a condition."""

from __future__ import annotations

import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import TypeVar

from services.cli.local_stack import children, cmdline, pids, stat

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "integration"))
from platform_stack import Stack  # noqa: E402

T = TypeVar("T")
RELIABLE = {  # on top of platform_stack.FAST
    "GRIP_MAX_UPLOAD_MB": "20",
    "GRIP_PUBLISH_GRACE_S": "2",
    "GRIP_WORKER_TIMEOUT_S": "3",
    "GRIP_BROKER_TIMEOUT_S": "1",
    "GRIP_WATCHDOG_INTERVAL_S": "1",
    "GRIP_RENDER_SECONDS": "1",
    "GRIP_HEADER_TIMEOUT_S": "1",
}


def in_group(pgid: int) -> list[int]:
    return [p for p in pids() if (st := stat(p)) is not None and st[1] == pgid]


def rss_kb(pid: int, field: str = "VmRSS") -> int:
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith(field + ":"):
            return int(line.split()[1])
    raise AssertionError(f"no {field} for {pid}")


def wait_for(what: str, probe: Callable[[], T | None], timeout: float = 60.0,
             every: float = 0.05) -> T:
    """The first truthy `probe()`, polled until `timeout` (then the test fails)."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        got = probe()
        if got:
            return got
        time.sleep(every)
    raise AssertionError(f"timed out after {timeout:g} s waiting for {what}")


def serve_pid(stack: Stack) -> int:
    return stack.procs[0].pid


def broker_pid(stack: Stack) -> int:
    return next(p for p in children(serve_pid(stack)) if "redis" in cmdline(p))


def worker_pid(stack: Stack) -> int:
    """The worker's parent (supervised by serve)."""
    return wait_for("the worker", lambda: next(
        (p for p in children(serve_pid(stack))
         if "services.cli.platform worker" in cmdline(p)), None))


def run_row(stack: Stack, run_id: int) -> dict:
    """The run's row as the database has it (what the API does not show: its worker)."""
    from services.store.db import reading
    from services.store.models import Run

    with reading(stack.db_url) as db:
        r = db.get(Run, run_id)
        return {"status": r.status, "stage": r.stage, "worker_host": r.worker_host,
                "attempt": r.attempt, "published_at": r.published_at}
