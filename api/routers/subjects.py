"""Subjects (pseudonymous) of the caller's organization."""

from __future__ import annotations

from typing import Annotated

from fastapi import APIRouter, HTTPException, Query, Response, status
from sqlalchemy.exc import IntegrityError

from api.deps import Caller, owned
from api.schemas import Offset, Page, RowId, SubjectIn, SubjectOut, SubjectPatch
from services.store import subjects
from services.store.db import reading, transaction
from services.store.models import Subject

router = APIRouter(tags=["subjects"])


def _conflict(code: str) -> HTTPException:
    return HTTPException(status.HTTP_409_CONFLICT, f"a subject with code {code!r} exists")


@router.post("/subjects", response_model=SubjectOut, status_code=201)
def create_subject(who: Caller, body: SubjectIn) -> SubjectOut:
    try:
        with transaction() as db:
            row = Subject(organization_id=who.organization_id, **body.model_dump())
            db.add(row)
            db.flush()
            return SubjectOut.of(row)
    except IntegrityError:
        raise _conflict(body.code) from None


@router.get("/subjects", response_model=Page[SubjectOut])
def list_subjects(who: Caller, code: str | None = None,
                  limit: Annotated[int, Query(ge=1, le=200)] = 50,
                  offset: Offset = 0) -> Page[SubjectOut]:
    with reading() as db:
        page = subjects.list_subjects(db, who.organization_id, code=code, limit=limit,
                                      offset=offset)
        return Page[SubjectOut].of(page, SubjectOut.of)


@router.get("/subjects/{subject_id}", response_model=SubjectOut)
def get_subject(who: Caller, subject_id: RowId) -> SubjectOut:
    with reading() as db:
        return SubjectOut.of(owned(db, Subject, subject_id, who, "subject"))


@router.patch("/subjects/{subject_id}", response_model=SubjectOut)
def update_subject(who: Caller, subject_id: RowId, body: SubjectPatch) -> SubjectOut:
    changes = body.model_dump(exclude_unset=True)
    try:
        with transaction() as db:
            row = owned(db, Subject, subject_id, who, "subject")
            for k, v in changes.items():
                setattr(row, k, v if k != "notes" or v is not None else "")
            db.flush()
            return SubjectOut.of(row)
    except IntegrityError:
        raise _conflict(str(changes.get("code"))) from None


@router.delete("/subjects/{subject_id}", status_code=204)
def delete_subject(who: Caller, subject_id: RowId) -> Response:
    """Delete a subject that has no sessions (409 otherwise)."""
    with transaction() as db:
        row = owned(db, Subject, subject_id, who, "subject")
        n = subjects.session_count(db, row.id)
        if n:
            raise HTTPException(status.HTTP_409_CONFLICT,
                                f"subject {subject_id} has {n} session(s); delete those first")
        db.delete(row)
    return Response(status_code=204)
