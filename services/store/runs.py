"""The run lifecycle, shared by the API (create, cancel) and the workers (claim, heartbeat,
hand off, complete, fail) and the watchdog (sweep). Every worker write is guarded by the run's
attempt number and the worker holding it, so a worker that lost its run (cancelled, taken over
after it went silent, or handed to the next stage's worker) can never overwrite what the
current owner or the user decided.

A run whose later stage runs as a task of its own (the render stage, on its own queue) is
*handed off*: its results are stored, it stays running at that stage with no worker, and a
claim for that stage takes it from there."""

from __future__ import annotations

import os
import socket
import uuid
from dataclasses import dataclass, field
from datetime import datetime, timedelta
from typing import Any

from sqlalchemy import select, update
from sqlalchemy.orm import Session

from services.store.models import (
    Artifact,
    Run,
    RunFrames,
    RunMetrics,
    RunStatus,
    SessionRecord,
    utcnow,
)
from services.store.pagination import Page, paginate

ACTIVE = (RunStatus.queued.value, RunStatus.running.value)
MAX_ERROR_CHARS = 4000


def worker_identity() -> str:
    """This process as a worker: 'host:pid'."""
    return f"{socket.gethostname()}:{os.getpid()}"


def pid_alive(pid: int) -> bool:
    """True when process `pid` exists on this machine."""
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def owner_gone(worker_host: str | None) -> bool:
    """True when `worker_host` names a process on this machine that no longer exists."""
    if not worker_host or ":" not in worker_host:
        return False
    host, _, pid = worker_host.rpartition(":")
    return host == socket.gethostname() and pid.isdigit() and not pid_alive(int(pid))


def budget_s(duration_s: float, base_s: float, per_session_s: float) -> float:
    """Time allowed for processing a session of `duration_s` seconds."""
    return base_s + per_session_s * max(0.0, duration_s)


def new_run(db: Session, session: SessionRecord, model_version: str, *, budget: float,
            queue_allowance_s: float) -> Run:
    """A queued run of `session` (flushed, so it has an id)."""
    now = utcnow()
    run = Run(organization_id=session.organization_id, session_id=session.id,
              model_version=model_version, status=RunStatus.queued.value, progress=0.0,
              timings={}, attempt=0, task_id=uuid.uuid4().hex, budget_s=budget,
              frame_layout={}, created_at=now,
              deadline_at=now + timedelta(seconds=queue_allowance_s + budget))
    db.add(run)
    db.flush()
    return run


@dataclass(frozen=True)
class Claim:
    """A worker's hold on a run: its attempt number and worker guard every later write.
    `stage` is the handed-off stage it was claimed for (None: processing from the start);
    `timings` the stage timings the run already has."""

    run_id: int
    attempt: int
    organization_id: int
    blob_key: str
    format: str
    budget_s: float
    worker: str = ""
    stage: str | None = None
    timings: dict[str, float] = field(default_factory=dict)


@dataclass(frozen=True)
class Busy:
    """The run is being processed by a live worker."""

    worker_host: str | None
    silent_s: float


@dataclass(frozen=True)
class HandedOff:
    """The run's results are stored; it waits for the worker of `stage`."""

    run_id: int
    stage: str


def list_runs(db: Session, organization_id: int, *, status: str | None = None,
              session_id: int | None = None, limit: int, offset: int) -> Page[Run]:
    """The organization's runs, newest first, optionally of one status or session."""
    where = [Run.organization_id == organization_id]
    if status is not None:
        where.append(Run.status == status)
    if session_id is not None:
        where.append(Run.session_id == session_id)
    return paginate(db, Run, where, [Run.id.desc()], limit, offset)


def artifacts(db: Session, run_id: int) -> list[Artifact]:
    """The run's artifacts in the order they were stored."""
    return list(db.scalars(select(Artifact).where(Artifact.run_id == run_id)
                           .order_by(Artifact.id)))


def artifact(db: Session, run_id: int, name: str) -> Artifact | None:
    """The run's artifact `name` (None when it has none)."""
    return db.scalar(select(Artifact).where(Artifact.run_id == run_id, Artifact.name == name))


def _handed_off(run: Run) -> bool:
    return run.status == RunStatus.running.value and run.worker_host is None


def claim(db: Session, run_id: int, worker: str, heartbeat_timeout_s: float,
          max_attempts: int = 3, now: datetime | None = None, *, stage: str | None = None
          ) -> Claim | Busy | HandedOff | None:
    """Take a run: for processing from the start (`stage` None), or for the handed-off stage
    `stage`. None: nothing to do (gone, already finished or cancelled, not waiting for
    `stage`, or failed here because its worker was lost on `max_attempts` attempts: a session
    that kills workers must not loop forever); Busy: a live worker has it; HandedOff (only
    when `stage` is None): its results are stored and it waits for that stage's worker. A
    running run is taken over when its worker was this process, is a dead process on this
    machine, or has been silent past `heartbeat_timeout_s`."""
    now = now or utcnow()
    run = db.get(Run, run_id, with_for_update=True)
    if run is None or RunStatus(run.status).terminal:
        return None
    handed_off = _handed_off(run)
    if stage is None and handed_off:
        return HandedOff(run.id, run.stage or "")
    if stage is not None and (run.status != RunStatus.running.value or run.stage != stage):
        return None
    if run.status == RunStatus.running.value and not handed_off:
        silent = (now - (run.heartbeat_at or run.started_at or now)).total_seconds()
        if not (run.worker_host == worker or owner_gone(run.worker_host)
                or silent > heartbeat_timeout_s):
            return Busy(run.worker_host, silent)
        if run.worker_host != worker and run.attempt >= max_attempts:
            run.status, run.finished_at = RunStatus.failed.value, now
            run.error = (f"its worker process was lost {_where(run)} on each of "
                         f"{run.attempt} attempts (last: {run.worker_host}); the session may "
                         "need more memory or time than a worker has")
            return None
    if stage is None:
        run.status = RunStatus.running.value
        run.attempt += 1
        run.started_at = run.started_at or now
        run.stage, run.progress = None, 0.0
    elif not handed_off:  # taken over from the stage's previous worker
        run.attempt += 1
    run.worker_host = worker
    run.heartbeat_at = now
    run.error = None
    session = db.get(SessionRecord, run.session_id)
    assert session is not None  # the foreign key cascades
    return Claim(run.id, run.attempt, run.organization_id, session.blob_key, session.format,
                 run.budget_s, worker=worker, stage=stage,
                 timings=dict(run.timings or {}) if stage is not None else {})


def _owned(claim: Claim) -> Any:
    return (Run.id == claim.run_id, Run.attempt == claim.attempt,
            Run.status == RunStatus.running.value, Run.worker_host == claim.worker)


def heartbeat(db: Session, claim: Claim, stage: str | None = None,
              progress: float | None = None, timings: dict[str, float] | None = None,
              now: datetime | None = None) -> bool:
    """Record liveness (and stage/progress); False when the worker no longer owns the run."""
    values: dict[str, Any] = {"heartbeat_at": now or utcnow()}
    if stage is not None:
        values["stage"] = stage
    if progress is not None:
        values["progress"] = min(1.0, max(0.0, float(progress)))
    if timings is not None:
        values["timings"] = timings
    result = db.execute(update(Run).where(*_owned(claim)).values(**values))
    return result.rowcount == 1


def still_owned(db: Session, claim: Claim) -> bool:
    return db.scalar(select(Run.id).where(*_owned(claim))) is not None


@dataclass
class Outcome:
    """What a successful run leaves: stored by `complete` in one transaction."""

    model_version: str
    fps: float | None
    num_frames: int
    frame_layout: dict[str, list[int]]
    timings: dict[str, float]
    metrics: dict[str, Any]
    artifacts: list[dict[str, Any]] = field(default_factory=list)  # Artifact column values


def _put_artifacts(db: Session, run_id: int, artifacts: list[dict[str, Any]]) -> None:
    """Add or replace (by name) the run's artifacts: a repeated store never duplicates one."""
    existing = {a.name: a for a in db.scalars(select(Artifact).where(Artifact.run_id == run_id))}
    for values in artifacts:
        row = existing.get(values["name"])
        if row is None:
            db.add(Artifact(run_id=run_id, **values))
        else:
            for k, v in values.items():
                setattr(row, k, v)


def _store_outcome(db: Session, claim: Claim, outcome: Outcome, write_frames: Any,
                   now: datetime) -> None:
    write_frames(db)
    metrics = db.get(RunMetrics, claim.run_id)
    if metrics is None:
        db.add(RunMetrics(run_id=claim.run_id, metrics=outcome.metrics))
    else:
        metrics.metrics, metrics.created_at = outcome.metrics, now
    _put_artifacts(db, claim.run_id, outcome.artifacts)
    db.flush()


def _outcome_values(outcome: Outcome) -> dict[str, Any]:
    return {"model_version": outcome.model_version, "fps": outcome.fps,
            "num_frames": outcome.num_frames, "frame_layout": outcome.frame_layout,
            "timings": outcome.timings, "error": None}


def complete(db: Session, claim: Claim, outcome: Outcome, write_frames: Any) -> bool:
    """Mark the run succeeded and store its frames (via `write_frames(db)`), metrics and
    artifacts, replacing anything an earlier attempt left. False (and nothing written) when the
    worker no longer owns the run; the caller's transaction must then be rolled back."""
    now = utcnow()
    result = db.execute(update(Run).where(*_owned(claim)).values(
        status=RunStatus.succeeded.value, progress=1.0, stage=None, finished_at=now,
        heartbeat_at=now, **_outcome_values(outcome)))
    if result.rowcount != 1:
        return False
    _store_outcome(db, claim, outcome, write_frames, now)
    return True


def hand_off(db: Session, claim: Claim, outcome: Outcome, write_frames: Any, stage: str,
             progress: float) -> bool:
    """Store the run's results as `complete` does, but leave it running at `stage` with no
    worker, for that stage's task to claim. False (nothing written; roll back) when the
    worker no longer owns the run."""
    now = utcnow()
    result = db.execute(update(Run).where(*_owned(claim)).values(
        stage=stage, progress=min(1.0, max(0.0, float(progress))), heartbeat_at=now,
        worker_host=None, published_at=None, **_outcome_values(outcome)))  # its stage's task
    # is in the outbox until sent (services.store.outbox.stalled_hand_offs)
    if result.rowcount != 1:
        return False
    _store_outcome(db, claim, outcome, write_frames, now)
    return True


def complete_stage(db: Session, claim: Claim, timings: dict[str, float],
                   artifacts: list[dict[str, Any]]) -> bool:
    """Finish a handed-off stage: add its artifacts and timings, mark the run succeeded.
    False (nothing written; roll back) when the worker no longer owns the run."""
    now = utcnow()
    merged = {**claim.timings, **timings}
    result = db.execute(update(Run).where(*_owned(claim)).values(
        status=RunStatus.succeeded.value, progress=1.0, stage=None, finished_at=now,
        heartbeat_at=now, timings=merged, error=None))
    if result.rowcount != 1:
        return False
    metrics = db.get(RunMetrics, claim.run_id)
    if metrics is not None and isinstance(metrics.metrics, dict):
        stored = metrics.metrics.get("timings_s")
        metrics.metrics = {**metrics.metrics,
                           "timings_s": {**(stored if isinstance(stored, dict) else {}),
                                         **timings}}
    _put_artifacts(db, claim.run_id, artifacts)
    db.flush()
    return True


def discard_results(db: Session, run_id: int) -> list[str]:
    """Delete the stored frames, metrics and artifacts of a cancelled run (results stored
    before it was cancelled in a handed-off stage); returns the artifacts' blob keys. Does
    nothing (returns []) unless the run is cancelled."""
    run = db.get(Run, run_id, with_for_update=True)
    if run is None or run.status != RunStatus.cancelled.value:
        return []
    arts = db.scalars(select(Artifact).where(Artifact.run_id == run_id)).all()
    keys = [a.blob_key for a in arts]
    for a in arts:
        db.delete(a)
    for row in db.scalars(select(RunFrames).where(RunFrames.run_id == run_id)).all():
        db.delete(row)
    metrics = db.get(RunMetrics, run_id)
    if metrics is not None:
        db.delete(metrics)
    db.flush()
    return keys


def fail(db: Session, claim: Claim, error: str, timings: dict[str, float] | None = None
         ) -> bool:
    """Mark the run failed with a reason a user can read; False when no longer owned."""
    values: dict[str, Any] = {"status": RunStatus.failed.value, "finished_at": utcnow(),
                              "error": error[:MAX_ERROR_CHARS]}
    if timings is not None:
        values["timings"] = timings
    result = db.execute(update(Run).where(*_owned(claim)).values(**values))
    return result.rowcount == 1


def release(db: Session, claim: Claim, reason: str) -> bool:
    """Put the run back in the queue (a transient error; the task will be retried): queued
    again, or, when claimed for a handed-off stage, handed off again at that stage."""
    status = RunStatus.queued if claim.stage is None else RunStatus.running
    result = db.execute(update(Run).where(*_owned(claim)).values(
        status=status.value, worker_host=None, error=reason[:MAX_ERROR_CHARS]))
    return result.rowcount == 1


def cancel(db: Session, run: Run) -> bool:
    """Cancel a queued or running run; False when it has already finished."""
    result = db.execute(update(Run).where(Run.id == run.id, Run.status.in_(ACTIVE)).values(
        status=RunStatus.cancelled.value, finished_at=utcnow(),
        error="cancelled by the user"))
    db.expire(run)
    return result.rowcount == 1


@dataclass
class Sweep:
    """What the watchdog did: runs to send to the queue again, runs handed off again to a
    stage's queue, and runs it failed."""

    requeue: list[tuple[int, str]] = field(default_factory=list)  # (run id, task id)
    failed: list[int] = field(default_factory=list)
    handed_off: list[tuple[int, str]] = field(default_factory=list)  # (run id, stage)


def _where(run: Run) -> str:
    if run.stage:
        return f"in stage {run.stage} at {100 * run.progress:.0f}%"
    return "before it started" if run.status == RunStatus.queued.value else "while starting"


def sweep(db: Session, *, heartbeat_timeout_s: float, max_attempts: int,
          now: datetime | None = None, handed_off_stages: tuple[str, ...] = ()) -> Sweep:
    """Fail runs past their deadline, and requeue running runs whose worker went silent or
    is a dead process on this machine (failing them instead once they have used
    `max_attempts`). A silent run in one of `handed_off_stages` is handed off again at its
    stage (its results are stored); a run waiting, handed off, for a stage's worker is left
    to its deadline."""
    now = now or utcnow()
    out = Sweep()
    overdue = db.scalars(select(Run).where(Run.status.in_(ACTIVE), Run.deadline_at < now)
                         .with_for_update()).all()
    for run in overdue:
        waited = (now - run.created_at).total_seconds()
        run.error = (f"did not finish by its deadline ({waited / 60:.0f} min after it was "
                     f"queued; processing is allowed {run.budget_s / 60:.0f} min): stopped "
                     f"{_where(run)}. The workers may be down or overloaded; re-process the "
                     "session to try again.")
        run.status, run.finished_at = RunStatus.failed.value, now
        out.failed.append(run.id)
    silent_since = now - timedelta(seconds=heartbeat_timeout_s)
    held = db.scalars(select(Run).where(Run.status == RunStatus.running.value,
                                        Run.worker_host.is_not(None))
                      .with_for_update()).all()
    lost = [r for r in held if (r.heartbeat_at is not None and r.heartbeat_at < silent_since)
            or owner_gone(r.worker_host)]  # silent, or its process on this machine died
    for run in lost:
        if run.attempt >= max_attempts:
            run.error = (f"its worker stopped responding {_where(run)} on each of "
                         f"{run.attempt} attempts (last: {run.worker_host}); the session may "
                         "need more memory or time than a worker has")
            run.status, run.finished_at = RunStatus.failed.value, now
            out.failed.append(run.id)
        elif run.stage in handed_off_stages:
            run.error = f"worker went silent {_where(run)}; handed to the {run.stage} queue again"
            run.worker_host, run.heartbeat_at, run.published_at = None, now, None
            run.attempt += 1  # the stage's claim of a handed-off run does not count one
            out.handed_off.append((run.id, run.stage))
        else:
            run.status, run.worker_host = RunStatus.queued.value, None
            run.error = f"worker went silent {_where(run)}; queued again"
            out.requeue.append((run.id, run.task_id))
    db.flush()
    return out
