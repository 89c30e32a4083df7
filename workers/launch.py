"""Start a Celery worker process (what `grip worker` runs)."""

from __future__ import annotations

import os

from services.settings import get_settings
from workers import embedded_broker

THREAD_VARS = ("OMP_NUM_THREADS", "MKL_NUM_THREADS", "OPENBLAS_NUM_THREADS")


def worker_argv(concurrency: int, beat: bool, loglevel: str) -> list[str]:
    s = get_settings()
    argv = ["worker", f"--concurrency={concurrency}", "--pool=prefork",
            f"--queues={s.queue},{s.maintenance_queue}", "--prefetch-multiplier=1",
            f"--loglevel={loglevel}", f"--hostname=grip{os.getpid()}@%h",
            "--without-gossip", "--without-mingle"]
    if beat:
        argv += ["--beat", f"--schedule={s.resolved_var_dir() / 'run' / 'celerybeat-schedule'}"]
    return argv


def run_worker(concurrency: int = 1, beat: bool = True, loglevel: str = "info") -> None:
    """Run a worker until it is stopped; starts the embedded broker when none is configured
    and none is running. `beat` also runs the watchdog schedule (one per deployment)."""
    if concurrency < 1:
        raise ValueError(f"concurrency={concurrency} must be at least 1")
    for var in THREAD_VARS:  # inherited by the pool processes: one compute thread each
        os.environ[var] = "1"
    s = get_settings()
    (s.resolved_var_dir() / "run").mkdir(parents=True, exist_ok=True)
    broker = embedded_broker.ensure(s.resolved_var_dir()) if s.embedded_broker else None
    try:
        from workers.celery_app import app

        app.worker_main(worker_argv(concurrency, beat, loglevel))
    finally:
        if broker is not None:
            broker.stop()
