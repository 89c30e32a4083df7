"""Celery tasks: process a run, render a processed run's preview video (its own queue; both
retried with backoff on transient errors only) and the watchdog. Each worker process sets
torch to one thread and loads the models once; the renderer is made on its first video."""

from __future__ import annotations

import contextlib
import logging
import os
import random
from collections.abc import Callable
from typing import Any

from celery.signals import worker_process_init, worker_ready, worker_shutdown
from sqlalchemy import update

from services.settings import get_settings
from services.store import outbox, runs
from services.store.db import dispose_all, transaction
from workers.celery_app import (
    PROCESS_TASK,
    RENDER_STAGE,
    RENDER_TASK,
    WATCHDOG_TASK,
    WORKER_UP_TIMEOUT_S,
    app,
    enqueue_run,
    enqueue_stage,
)
from workers.execute import Report, TransientFailure, execute, execute_render, give_up

log = logging.getLogger(__name__)
ENDED = ("succeeded", "failed", "cancelled", "skipped")  # reports after which a run is over
_HEARTBEAT: Any = None  # the worker parent's heartbeat thread (workers.heartbeat)


def limit_threads() -> None:
    """One compute thread per worker process (set before torch is imported, and after)."""
    for var in ("OMP_NUM_THREADS", "MKL_NUM_THREADS", "OPENBLAS_NUM_THREADS"):
        os.environ[var] = "1"
    import torch

    torch.set_num_threads(1)
    with contextlib.suppress(RuntimeError):  # already set in this process
        torch.set_num_interop_threads(1)


def load_models() -> None:
    """Load what the pipeline needs once per process, before the first run."""
    from services import pipeline

    warm = getattr(pipeline, "load_models", None)
    if warm is not None:
        warm()
        return
    from services.kinematics.infer import DEFAULT_FILE, shipped_model

    if (get_settings().weights_dir / DEFAULT_FILE).exists():
        shipped_model()


@worker_process_init.connect
def _init_process(**_: Any) -> None:
    dispose_all()  # never share the parent's database connections across fork
    limit_threads()
    try:
        load_models()
    except Exception:  # a broken checkpoint fails each run with its message instead
        log.exception("loading the models failed")


def backoff_s(retries: int) -> float:
    """Exponential backoff with jitter for retry number `retries` (0-based)."""
    base = get_settings().retry_backoff_s * (2 ** retries)
    return base * random.uniform(0.8, 1.2)


def _with_retries(task: Any, run_id: int, run: Callable[[int], Report]) -> str:
    """`run(run_id)`, retried with backoff on transient errors, then given up on."""
    try:
        report = run(run_id)
    except TransientFailure as e:
        if task.request.retries >= get_settings().task_retries:
            give_up(run_id, str(e))
            _admit_next(run_id)
            return "failed"
        raise task.retry(exc=e.cause, countdown=backoff_s(task.request.retries),
                         max_retries=get_settings().task_retries) from e
    log.info("run %s: %s %s", run_id, report.status, report.detail)
    if report.status in ENDED:
        _admit_next(run_id)
    return report.status


def _admit_next(run_id: int) -> None:
    """The run ended: publish its organization's next waiting runs its quota admits."""
    quota = get_settings().tenant_max_in_flight
    if quota <= 0:
        return
    try:
        with transaction() as db:
            run = db.get(runs.Run, run_id)
            nxt = [] if run is None else outbox.admit(
                db, outbox.waiting(db, run.organization_id, quota), quota)
        _publish(nxt)
    except Exception as e:  # the watchdog publishes them on its next sweep
        log.warning("run %s: publishing the next run failed (%s)", run_id, e)


@app.task(name=PROCESS_TASK, bind=True, acks_late=True, reject_on_worker_lost=True)
def process_run(self: Any, run_id: int) -> str:
    """Process run `run_id` up to its render stage; returns the state it left it in."""
    return _with_retries(self, run_id, execute)


@app.task(name=RENDER_TASK, bind=True, acks_late=True, reject_on_worker_lost=True)
def render_run(self: Any, run_id: int) -> str:
    """Render the preview video of processed run `run_id` and finish it; returns its state."""
    return _with_retries(self, run_id, execute_render)


def _publish(due: list[outbox.Due]) -> list[int]:
    """Send the tasks of outbox runs, recording each that got through; stops at the first
    broker error (the rest wait for the next sweep)."""
    sent = []
    for d in due:
        try:
            enqueue_run(d.run_id, d.task_id, d.budget_s)
        except Exception as e:
            log.warning("watchdog: publishing run %s failed (%s); next sweep", d.run_id, e)
            break
        with transaction() as db:
            outbox.mark_published(db, [d.run_id])
        sent.append(d.run_id)
    return sent


def _hand_off(hand_offs: list[outbox.HandOff]) -> list[int]:
    """Send the stage tasks of handed-off runs, recording each that got through."""
    sent = []
    for h in hand_offs:
        try:
            enqueue_stage(h.run_id, h.stage, h.budget_s)
        except Exception as e:
            log.warning("watchdog: handing run %s to %s failed (%s)", h.run_id, h.stage, e)
            break
        with transaction() as db:
            outbox.mark_published(db, [h.run_id])
        sent.append(h.run_id)
    return sent


@app.task(name=WATCHDOG_TASK)
def watchdog() -> dict[str, list[int]]:
    """Fail runs past their deadline; requeue runs whose worker went silent or died (to the
    render queue when it was rendering); publish queued runs the outbox holds (committed but
    never sent, or sent long ago and still waiting)."""
    s = get_settings()
    with transaction() as db:
        swept = runs.sweep(db, heartbeat_timeout_s=s.heartbeat_timeout_s,
                           max_attempts=s.max_attempts, handed_off_stages=(RENDER_STAGE,))
        rows = {run_id: db.get(runs.Run, run_id)
                for run_id, _ in swept.requeue + swept.handed_off}
        budgets = {run_id: r.budget_s for run_id, r in rows.items()}
        requeue = [outbox.Due(r, t, budgets[r], rows[r].organization_id)
                   for r, t in swept.requeue]
        if requeue:  # back in the outbox until sent again
            db.execute(update(runs.Run).where(runs.Run.id.in_([d.run_id for d in requeue]))
                       .values(published_at=None))
    requeued = _publish(requeue)
    with transaction() as db:
        due = outbox.due(db, grace_s=s.publish_grace_s, republish_after_s=s.republish_after_s,
                         quota=s.tenant_max_in_flight)
        stalled = outbox.stalled_hand_offs(db, (RENDER_STAGE,), grace_s=s.publish_grace_s,
                                           republish_after_s=s.republish_after_s)
    hand_offs = [outbox.HandOff(r, stage, budgets[r]) for r, stage in swept.handed_off]
    handed = _hand_off(hand_offs + [h for h in stalled if h.run_id not in rows])
    published = _publish([d for d in due if d.run_id not in requeued])
    if requeue or swept.failed or handed or published:
        log.warning("watchdog: requeued %s, handed off again %s, failed %s, published from "
                    "the outbox %s", requeued, handed, swept.failed, published)
    return {"requeued": requeued, "failed": swept.failed, "handed_off": handed,
            "published": published}


@worker_ready.connect
def _worker_ready(sender: Any = None, **_: Any) -> None:
    """In the worker's parent: start its heartbeat (readiness) and sweep once now, so runs
    a dead predecessor left are recovered without waiting for the schedule."""
    global _HEARTBEAT
    from workers.heartbeat import Heartbeat

    _HEARTBEAT = Heartbeat(getattr(sender, "hostname", None) or runs.worker_identity()).start()
    try:
        watchdog.apply_async(expires=WORKER_UP_TIMEOUT_S)  # runs once a pool process is up
    except Exception as e:  # the schedule sweeps later
        log.warning("sweeping at start-up failed: %s", e)


@worker_shutdown.connect
def _worker_shutdown(**_: Any) -> None:
    if _HEARTBEAT is not None:
        _HEARTBEAT.stop()
