"""The Celery application: broker from settings (GRIP_BROKER_URL, else the embedded broker),
reliable delivery (late acks, prefetch 1, requeue when a worker process dies), the render
stage on a queue of its own, and the watchdog on a beat schedule."""

from __future__ import annotations

from typing import Any

from celery import Celery

from services.settings import get_settings
from workers import embedded_broker

PROCESS_TASK = "grip.process_run"
RENDER_TASK = "grip.render_run"
WATCHDOG_TASK = "grip.watchdog"
RENDER_STAGE = "render"  # services.pipeline.RENDER_STAGE (not imported here: no torch in the
# worker's parent process)
TIME_LIMIT_GRACE_S = 30.0


def resolved_broker_url() -> str:
    s = get_settings()
    return s.broker_url or embedded_broker.broker_url(s.resolved_var_dir())


def make_app() -> Celery:
    s = get_settings()
    app = Celery("grip", broker=resolved_broker_url(), include=["workers.tasks"])
    app.conf.update(
        result_backend=s.result_backend or None,
        task_ignore_result=not s.result_backend,
        task_acks_late=True,
        task_reject_on_worker_lost=True,  # a killed worker process → the run is redelivered
        worker_prefetch_multiplier=1,
        task_default_queue=s.queue,
        task_routes={WATCHDOG_TASK: {"queue": s.maintenance_queue},
                     RENDER_TASK: {"queue": s.render_queue}},
        task_serializer="json",
        accept_content=["json"],
        broker_connection_retry_on_startup=True,
        broker_transport_options={"visibility_timeout": s.visibility_timeout_s},
        worker_hijack_root_logger=False,
        worker_send_task_events=False,
        beat_schedule={"watchdog": {"task": WATCHDOG_TASK,
                                    "schedule": s.watchdog_interval_s,
                                    "options": {"expires": s.watchdog_interval_s}}},
        beat_schedule_filename=str(s.resolved_var_dir() / "run" / "celerybeat-schedule"),
        timezone="UTC",
    )
    return app


app = make_app()


def enqueue_run(run_id: int, task_id: str, budget_s: float) -> None:
    """Send a run to the workers, with its time limits."""
    app.send_task(PROCESS_TASK, args=[run_id], task_id=task_id,
                  queue=get_settings().queue, soft_time_limit=budget_s,
                  time_limit=budget_s + TIME_LIMIT_GRACE_S)


def enqueue_stage(run_id: int, stage: str, budget_s: float) -> None:
    """Send a handed-off run to the queue of its stage (the render stage: the render queue)."""
    if stage != RENDER_STAGE:
        raise ValueError(f"stage {stage!r} does not run as a task of its own")
    app.send_task(RENDER_TASK, args=[run_id], queue=get_settings().render_queue,
                  soft_time_limit=budget_s, time_limit=budget_s + TIME_LIMIT_GRACE_S)


def broker_ready(timeout_s: float = 2.0) -> None:
    """Raise unless the broker answers."""
    with app.connection_for_write() as conn:
        conn.ensure_connection(max_retries=1, interval_start=0, interval_step=0,
                               timeout=timeout_s)
        client: Any = getattr(conn.default_channel, "client", None)
        if client is not None and hasattr(client, "ping"):
            client.ping()
