"""Sessions: upload (deduplicated by sha256), list, read, re-process."""

from __future__ import annotations

import hashlib
import os
import re
import uuid
from datetime import datetime
from pathlib import Path
from typing import Annotated

from fastapi import APIRouter, File, Form, Header, Query, Response, UploadFile
from fastapi.responses import StreamingResponse
from sqlalchemy.orm import Session

from api.deps import Caller, owned
from api.observability import UPLOAD_BYTES
from api.publish import PUBLISHER
from api.ranges import blob_response
from api.schemas import ErrorOut, FilterId, Offset, Page, RowId, RunOut, SessionOut, UploadOut
from services.sensors.format import load_and_validate
from services.settings import get_settings
from services.store import runs, sessions, uploads
from services.store.blobs import open_blob_store
from services.store.db import reading, transaction
from services.store.models import Run, SessionRecord
from services.store.uploads import UploadRejected
from services.weights.manifest import model_version

router = APIRouter(tags=["sessions"])
MULTIPART_SLACK_BYTES = 1 << 20  # form boundaries and the metadata field
_SUFFIX = re.compile(r"^\.[a-z0-9]{1,8}$")
CONTENT_TYPES = {"npz": "application/octet-stream", "csv": "text/csv"}
SPOOL_PREFIX = "upload-"  # upload-<pid>-<uuid>.<suffix> under var/tmp


def limit_bytes() -> int:
    return int(get_settings().max_upload_mb * 1e6)


def new_run(db: Session, record: SessionRecord) -> Run:
    """A queued run of `record` with the shipped model version and its time budget."""
    s = get_settings()
    return runs.new_run(db, record, model_version(s.weights_dir, s.dynamics_base),
                        budget=runs.budget_s(record.duration_s, s.run_budget_base_s,
                                             s.run_budget_per_session_s),
                        queue_allowance_s=s.run_queue_allowance_s)


def enqueue(run: Run) -> None:
    """Send a committed run's task, waiting a bounded time (else the outbox delivers it)."""
    PUBLISHER.publish(run)


def _spool_path(filename: str) -> Path:
    tmp = get_settings().resolved_var_dir() / "tmp"
    tmp.mkdir(parents=True, exist_ok=True)
    suffix = Path(filename).suffix.lower()
    return tmp / (f"{SPOOL_PREFIX}{os.getpid()}-{uuid.uuid4().hex}"
                  f"{suffix if _SUFFIX.match(suffix) else ''}")


def remove_orphaned_spools(tmp: Path) -> list[Path]:
    """Remove the spooled uploads of API processes that no longer run (killed mid-upload);
    returns what was removed."""
    from services.store.runs import pid_alive

    gone = []
    for path in tmp.glob(f"{SPOOL_PREFIX}*") if tmp.is_dir() else ():
        pid = path.name[len(SPOOL_PREFIX):].split("-", 1)[0]
        if pid.isdigit() and not pid_alive(int(pid)):
            path.unlink(missing_ok=True)
            gone.append(path)
    return gone


def _calibrated(raw: uploads.Spooled, out: Path) -> uploads.Spooled:
    """The session calibrated from a raw recording (.zip of the generic device layout)."""
    from services.sensors.devices.archive import calibrate_archive
    from services.sensors.format import Problem

    try:
        calibrate_archive(raw.path, out)
    except ValueError as e:
        raise UploadRejected([Problem(field="file", problem=str(e))]) from None
    data = out.read_bytes()
    return uploads.Spooled(out, Path(raw.filename).stem + ".npz", len(data),
                           hashlib.sha256(data).hexdigest())


@router.post("/sessions", response_model=UploadOut, status_code=201,
             max_body_size=limit_bytes() + MULTIPART_SLACK_BYTES,
             responses={200: {"model": UploadOut, "description": "the same bytes were uploaded "
                                                                 "before: the existing session"},
                        413: {"model": ErrorOut}, 422: {"model": ErrorOut}})
def upload_session(
    who: Caller, response: Response,
    file: Annotated[UploadFile, File(description="session file, format v1 (.npz or .csv), "
                                                 "or a raw device recording (.zip)")],
    metadata: Annotated[str | None, Form(description='JSON: {"subject_id" | "subject_code", '
                                                     '"recorded_at", "notes"}')] = None,
) -> UploadOut:
    """Upload a session: 201 with the new session and its queued run; 200 with the existing
    one when the organization uploaded the same bytes before; 422 listing every problem."""
    meta_problems = []
    try:
        meta = uploads.parse_metadata(metadata)
    except UploadRejected as e:
        meta, meta_problems = uploads.UploadMetadata(), e.problems
    dest = _spool_path(file.filename or "")
    calibrated = dest.with_suffix(".npz")
    try:
        spooled = uploads.spool(file.file, dest, file.filename or "", limit_bytes())
        if dest.suffix == ".zip":  # a raw device recording: calibrate it into a session
            spooled = _calibrated(spooled, calibrated)
        if meta_problems:
            raise UploadRejected(meta_problems + load_and_validate(spooled.path))
        got = uploads.ingest(spooled, organization_id=who.organization_id,
                             user_id=who.user_id, metadata=meta, blobs=open_blob_store(),
                             make_run=new_run, enqueue=enqueue)
    finally:
        dest.unlink(missing_ok=True)
        calibrated.unlink(missing_ok=True)
    if got.created:
        UPLOAD_BYTES.inc(spooled.size)
    response.status_code = 201 if got.created else 200
    return UploadOut(session=SessionOut.of(got.session),
                     run=RunOut.of(got.run) if got.run else None, created=got.created)


@router.get("/sessions", response_model=Page[SessionOut])
def list_sessions(
    who: Caller,
    subject_id: FilterId = None,
    format: Annotated[str | None, Query(pattern="^(npz|csv)$")] = None,
    sha256: Annotated[str | None, Query(pattern="^[0-9a-f]{64}$")] = None,
    recorded_from: datetime | None = None,
    recorded_to: datetime | None = None,
    uploaded_from: datetime | None = None,
    uploaded_to: datetime | None = None,
    limit: Annotated[int, Query(ge=1, le=200)] = 50,
    offset: Offset = 0,
) -> Page[SessionOut]:
    """The organization's sessions, newest first, filtered and paginated."""
    filters = sessions.SessionFilter(
        subject_id=subject_id, format=format, sha256=sha256, recorded_from=recorded_from,
        recorded_to=recorded_to, uploaded_from=uploaded_from, uploaded_to=uploaded_to)
    with reading() as db:
        page = sessions.list_sessions(db, who.organization_id, filters, limit=limit,
                                      offset=offset)
        return Page[SessionOut].of(page, SessionOut.of)


@router.get("/sessions/{session_id}", response_model=SessionOut)
def get_session(who: Caller, session_id: RowId) -> SessionOut:
    with reading() as db:
        return SessionOut.of(owned(db, SessionRecord, session_id, who, "session"))


@router.get("/sessions/{session_id}/file")
def download_session(who: Caller, session_id: RowId,
                     range: Annotated[str | None, Header()] = None) -> StreamingResponse:
    """The file as uploaded (HTTP range requests supported)."""
    with reading() as db:
        row = owned(db, SessionRecord, session_id, who, "session")
    return blob_response(open_blob_store(), row.blob_key, range,
                         CONTENT_TYPES.get(row.format, "application/octet-stream"),
                         f"session-{row.id}.{row.format}")


@router.get("/sessions/{session_id}/runs", response_model=list[RunOut])
def session_runs(who: Caller, session_id: RowId) -> list[RunOut]:
    with reading() as db:
        owned(db, SessionRecord, session_id, who, "session")
        return [RunOut.of(r) for r in sessions.runs_of(db, session_id)]


@router.post("/sessions/{session_id}/runs", response_model=RunOut, status_code=201)
def reprocess(who: Caller, session_id: RowId) -> RunOut:
    """Process the session again (with the shipped model version) as a new run."""
    with transaction() as db:
        record = owned(db, SessionRecord, session_id, who, "session")
        run = new_run(db, record)
    enqueue(run)  # committed: the outbox delivers it if the broker does not answer now
    return RunOut.of(run)
