"""The subjects' queries (pseudonymous subjects of an organization)."""

from __future__ import annotations

from sqlalchemy import func, select
from sqlalchemy.orm import Session

from services.store.models import SessionRecord, Subject
from services.store.pagination import Page, paginate


def list_subjects(db: Session, organization_id: int, *, code: str | None, limit: int,
                  offset: int) -> Page[Subject]:
    """The organization's subjects by id, optionally only the one with `code`."""
    where = [Subject.organization_id == organization_id]
    if code is not None:
        where.append(Subject.code == code)
    return paginate(db, Subject, where, [Subject.id], limit, offset)


def session_count(db: Session, subject_id: int) -> int:
    """How many sessions the subject has."""
    return db.scalar(select(func.count()).select_from(SessionRecord)
                     .where(SessionRecord.subject_id == subject_id)) or 0
