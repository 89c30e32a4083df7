"""Start a Celery worker process (what `grip worker` runs)."""

from __future__ import annotations

import os

from services.settings import get_settings
from workers import embedded_broker

THREAD_VARS = ("OMP_NUM_THREADS", "MKL_NUM_THREADS", "OPENBLAS_NUM_THREADS")
QUEUES = ("runs", "render", "maintenance")  # what a worker consumes, by role


def queue_names(roles: tuple[str, ...] = QUEUES) -> list[str]:
    """The Celery queues (from settings) of the worker roles `roles`."""
    s = get_settings()
    names = {"runs": s.queue, "render": s.render_queue, "maintenance": s.maintenance_queue}
    unknown = [r for r in roles if r not in names]
    if unknown or not roles:
        raise ValueError(f"queues {', '.join(unknown) or '(none)'}: choose from "
                         + ", ".join(QUEUES))
    return [names[r] for r in roles]


def worker_argv(concurrency: int, beat: bool, loglevel: str,
                roles: tuple[str, ...] = QUEUES) -> list[str]:
    s = get_settings()
    argv = ["worker", f"--concurrency={concurrency}", "--pool=prefork",
            f"--queues={','.join(queue_names(roles))}", "--prefetch-multiplier=1",
            f"--loglevel={loglevel}", f"--hostname=grip{os.getpid()}@%h",
            "--without-gossip", "--without-mingle"]
    if beat:
        argv += ["--beat", f"--schedule={s.resolved_var_dir() / 'run' / 'celerybeat-schedule'}"]
    return argv


def run_worker(concurrency: int = 1, beat: bool = True, loglevel: str = "info",
               roles: tuple[str, ...] = QUEUES) -> None:
    """Run a worker until it is stopped; starts the embedded broker when none is configured
    and none is running. `beat` also runs the watchdog schedule (one per deployment); `roles`
    are the queues it takes tasks from (runs: processing, render: preview videos,
    maintenance: the watchdog). The render stage's OpenGL context is made in each pool
    process on its first video, never in this parent process."""
    if concurrency < 1:
        raise ValueError(f"concurrency={concurrency} must be at least 1")
    queue_names(roles)  # fail before starting anything
    for var in THREAD_VARS:  # inherited by the pool processes: one compute thread each
        os.environ[var] = "1"
    s = get_settings()
    (s.resolved_var_dir() / "run").mkdir(parents=True, exist_ok=True)
    broker = embedded_broker.ensure(s.resolved_var_dir()) if s.embedded_broker else None
    try:
        from workers.celery_app import app

        app.worker_main(worker_argv(concurrency, beat, loglevel, roles))
    finally:
        if broker is not None:
            broker.stop()
