"""Where the time of runs goes, read for monitoring: queue wait, processing time and stage
times of finished runs, and the age of the oldest queued one."""

from __future__ import annotations

from dataclasses import dataclass
from datetime import datetime

from sqlalchemy import func, select
from sqlalchemy.orm import Session

from services.store.models import Run, RunStatus

TERMINAL = [s.value for s in RunStatus if s.terminal]


@dataclass(frozen=True)
class FinishedRun:
    """One finished run's times, s (None where the run never started)."""

    status: str
    queue_wait_s: float | None
    processing_s: float | None
    stages: dict[str, float]


def finished_between(db: Session, after: datetime, until: datetime) -> list[FinishedRun]:
    """The runs that finished in (after, until]."""
    rows = db.execute(select(Run.status, Run.created_at, Run.started_at, Run.finished_at,
                             Run.timings)
                      .where(Run.status.in_(TERMINAL), Run.finished_at > after,
                             Run.finished_at <= until)).all()
    out = []
    for status, created, started, finished, timings in rows:
        stages = {str(k): float(v) for k, v in (timings or {}).items()
                  if isinstance(v, int | float) and v >= 0}
        out.append(FinishedRun(
            status=status,
            queue_wait_s=None if started is None else (started - created).total_seconds(),
            processing_s=None if started is None else (finished - started).total_seconds(),
            stages=stages))
    return out


def oldest_queued(db: Session) -> datetime | None:
    """When the longest-waiting queued run was queued (None: the queue is empty)."""
    return db.scalar(select(func.min(Run.created_at)).where(Run.status == RunStatus.queued.value))


def status_counts(db: Session, organization_id: int | None = None) -> dict[str, int]:
    """How many runs there are in each status (of one organization, or of all)."""
    q = select(Run.status, func.count()).group_by(Run.status)
    if organization_id is not None:
        q = q.where(Run.organization_id == organization_id)
    return dict(db.execute(q).tuples().all())
