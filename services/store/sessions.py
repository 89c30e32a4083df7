"""The sessions' read queries (the upload itself is `uploads`)."""

from __future__ import annotations

from dataclasses import dataclass
from datetime import datetime

from sqlalchemy import ColumnElement, select
from sqlalchemy.orm import Session

from services.store.models import Run, SessionRecord
from services.store.pagination import Page, paginate


@dataclass(frozen=True)
class SessionFilter:
    """Which sessions to list; each bound is inclusive below and exclusive above."""

    subject_id: int | None = None
    format: str | None = None
    sha256: str | None = None
    recorded_from: datetime | None = None
    recorded_to: datetime | None = None
    uploaded_from: datetime | None = None
    uploaded_to: datetime | None = None

    def conditions(self) -> list[ColumnElement[bool]]:
        where: list[ColumnElement[bool]] = []
        for col, value in ((SessionRecord.subject_id, self.subject_id),
                           (SessionRecord.format, self.format),
                           (SessionRecord.sha256, self.sha256)):
            if value is not None:
                where.append(col == value)
        for col, lo, hi in ((SessionRecord.recorded_at, self.recorded_from, self.recorded_to),
                            (SessionRecord.uploaded_at, self.uploaded_from, self.uploaded_to)):
            if lo is not None:
                where.append(col >= lo)
            if hi is not None:
                where.append(col < hi)
        return where


def list_sessions(db: Session, organization_id: int, filters: SessionFilter, *, limit: int,
                  offset: int) -> Page[SessionRecord]:
    """The organization's sessions, newest upload first."""
    where = [SessionRecord.organization_id == organization_id, *filters.conditions()]
    return paginate(db, SessionRecord, where,
                    [SessionRecord.uploaded_at.desc(), SessionRecord.id.desc()], limit, offset)


def runs_of(db: Session, session_id: int) -> list[Run]:
    """The session's runs, oldest first."""
    return list(db.scalars(select(Run).where(Run.session_id == session_id).order_by(Run.id)))
