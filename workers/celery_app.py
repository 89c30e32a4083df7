"""The Celery application: broker from settings (GRIP_BROKER_URL, else the embedded broker),
reliable delivery (late acks, prefetch 1, requeue when a worker process dies), the render
stage on a queue of its own, and the watchdog on a beat schedule."""

from __future__ import annotations

from typing import Any

from celery import Celery

from services.pipeline import RENDER_STAGE
from services.settings import get_settings
from workers import embedded_broker

PROCESS_TASK = "grip.process_run"
RENDER_TASK = "grip.render_run"
WATCHDOG_TASK = "grip.watchdog"
TIME_LIMIT_GRACE_S = 30.0
SOCKET_SCHEME = "redis+socket://"
WORKER_UP_TIMEOUT_S = 120.0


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
        # a new pool process loads torch and the models before it reports up (seconds on a
        # busy machine): without this bound it is killed after 4 s, again and again
        worker_proc_alive_timeout=WORKER_UP_TIMEOUT_S,
        task_default_queue=s.queue,
        task_routes={WATCHDOG_TASK: {"queue": s.maintenance_queue},
                     RENDER_TASK: {"queue": s.render_queue}},
        task_serializer="json",
        accept_content=["json"],
        broker_connection_retry_on_startup=True,
        # every broker call is bounded: a stalled Redis raises instead of hanging a thread
        broker_transport_options={"visibility_timeout": s.visibility_timeout_s,
                                  "socket_timeout": s.broker_timeout_s,
                                  "socket_connect_timeout": s.broker_timeout_s,
                                  "socket_keepalive": True,
                                  # a command that timed out in a stall is retried on a fresh
                                  # connection: an ack lost that way wedged the consumer
                                  "retry_on_timeout": True},
        broker_connection_timeout=s.broker_timeout_s,
        task_publish_retry_policy={"max_retries": 2, "interval_start": 0,
                                   "interval_step": 0.5, "interval_max": 1},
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


def redis_client(timeout_s: float) -> Any:
    """A Redis client of the broker (redis://… or the embedded redis+socket://…) whose every
    call gives up after `timeout_s`."""
    import redis

    url = resolved_broker_url()
    bounds = {"socket_timeout": timeout_s, "socket_connect_timeout": timeout_s}
    if url.startswith(SOCKET_SCHEME):
        return redis.Redis(unix_socket_path=url[len(SOCKET_SCHEME):], **bounds)
    return redis.Redis.from_url(url, **bounds)


def broker_ready(timeout_s: float = 2.0) -> None:
    """Raise unless the broker answers within `timeout_s`."""
    client = redis_client(timeout_s)
    try:
        client.ping()
    finally:
        client.close()
