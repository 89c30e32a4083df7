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
import subprocess
import time
import uuid
from pathlib import Path
from typing import Any

from services.cli import local_stack as ls

READY_TIMEOUT_S = 120.0
POLL_S = 0.25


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

    base = base.resolve()
    base.mkdir(parents=True, exist_ok=True)
    tag = uuid.uuid4().hex[:10]
    schema, queues = f"grip_bench_{tag}", ls.queue_settings(f"grip-bench-{tag}")
    db_url = ls.create_schema(admin_url, schema)
    port = ls.free_port()
    env = ls.clean_env(GRIP_VAR_DIR=str(base / "var"), GRIP_PORT=str(port),
                       GRIP_DATABASE_URL=db_url, GRIP_BROKER_URL=broker_url,
                       GRIP_BLOB_URL=(base / "blobs").as_uri(), PYTHONUNBUFFERED="1",
                       # one clinic may keep every worker busy
                       GRIP_TENANT_MAX_IN_FLIGHT=str(workers), **queues)
    stack = ls.Processes(base, env)
    url = f"http://127.0.0.1:{port}"
    try:
        key = subprocess.run([*ls.CLI, "admin", "create-key", "--email", "bench@clinic.test",
                              "--org", f"bench-{tag}"], env=env, capture_output=True, text=True,
                             check=True, timeout=120).stdout.strip().splitlines()[-1]
        stack.spawn("serve", "serve", "--port", str(port))
        for _ in range(workers):
            stack.spawn("worker", "worker", "--concurrency", "1", "--no-beat",
                        "--queues", "runs", "--loglevel", "warning")
        stack.wait_ready(url, READY_TIMEOUT_S)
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
                                   f"within {timeout_s:.0f} s:\n" + stack.log_tail(3000))
            for rid, (status, stage, _, host) in _run_states(db_url, ids).items():
                if host:
                    held_by.setdefault(rid, host)
                if rid not in done and (stage == "render"
                                        or status not in ("queued", "running")):
                    done[rid] = time.perf_counter() - t0
            time.sleep(POLL_S)
        states = _run_states(db_url, ids)
    finally:
        stack.stop()
        with contextlib.suppress(Exception):
            ls.drop_schema(admin_url, schema)
        with contextlib.suppress(Exception):
            ls.drop_queues(broker_url, list(queues.values()))
    makespan = max(done.values())
    return {"workers": workers, "sessions": len(ids), "upload_s": round(uploaded, 2),
            "makespan_s": round(makespan, 2),
            "sessions_per_min": round(60.0 * len(ids) / makespan, 2),
            "processed": sum(s[1] == "render" for s in states.values()),
            "failed": sum(s[0] == "failed" for s in states.values()),
            "claimed_more_than_once": sum(s[2] != 1 for s in states.values()),
            "worker_processes_used": len(set(held_by.values())),
            "load_average_after": round(os.getloadavg()[0], 2)}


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
