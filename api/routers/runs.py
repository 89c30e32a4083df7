"""Runs: status, live progress (Server-Sent Events), cancel, and results."""

from __future__ import annotations

import asyncio
import time
from collections.abc import AsyncIterator
from typing import Annotated

import numpy as np
from fastapi import APIRouter, Header, HTTPException, Query, Request, status
from fastapi.concurrency import run_in_threadpool
from fastapi.responses import Response, StreamingResponse

from api.cache import RESULTS, json_response
from api.deps import Caller, owned
from api.errors import Unprocessable
from api.ranges import blob_response
from api.schemas import (
    ArtifactOut,
    ErrorOut,
    FilterId,
    FramesOut,
    MetricsOut,
    Offset,
    Page,
    RowId,
    RunOut,
)
from services.analysis.exports import FORMATS, MEDIA_TYPES, export
from services.result import RESULT_NAME, Result, SubjectSize
from services.settings import get_settings
from services.store import frames, runs
from services.store.accounts import Principal
from services.store.blobs import open_blob_store
from services.store.db import reading, transaction
from services.store.models import Run, RunMetrics, RunStatus, SessionRecord, Subject

router = APIRouter(tags=["runs"])
MAX_FRAMES_PER_REQUEST = 3600
KEEPALIVE_S = 15.0
DECIMALS = 6


def _run(run_id: int, who: Principal) -> Run:
    with reading() as db:
        return owned(db, Run, run_id, who, "run")


def _succeeded(run: Run) -> Run:
    if run.status != RunStatus.succeeded.value:
        raise HTTPException(status.HTTP_409_CONFLICT,
                            f"run {run.id} is {run.status}; results exist once it succeeded")
    return run


@router.get("/runs", response_model=Page[RunOut])
def list_runs(who: Caller,
              status_: Annotated[str | None, Query(alias="status",
                                                   pattern="^(queued|running|succeeded|"
                                                           "failed|cancelled)$")] = None,
              session_id: FilterId = None,
              limit: Annotated[int, Query(ge=1, le=200)] = 50,
              offset: Offset = 0) -> Page[RunOut]:
    with reading() as db:
        page = runs.list_runs(db, who.organization_id, status=status_, session_id=session_id,
                              limit=limit, offset=offset)
        return Page[RunOut].of(page, RunOut.of)


@router.get("/runs/{run_id}", response_model=RunOut)
def get_run(who: Caller, run_id: RowId) -> RunOut:
    return RunOut.of(_run(run_id, who))


@router.post("/runs/{run_id}/cancel", response_model=RunOut,
             responses={409: {"model": ErrorOut}})
def cancel_run(who: Caller, run_id: RowId) -> RunOut:
    """Cancel a queued or running run (a running one stops at its next stage)."""
    with transaction() as db:
        run = owned(db, Run, run_id, who, "run")
        if not runs.cancel(db, run):
            raise HTTPException(status.HTTP_409_CONFLICT,
                                f"run {run_id} has already {run.status}")
        db.refresh(run)
        return RunOut.of(run)


def _event(name: str, seq: int, data: str) -> str:
    return f"id: {seq}\nevent: {name}\ndata: {data}\n\n"


@router.get("/runs/{run_id}/events", response_class=StreamingResponse,
            responses={200: {"content": {"text/event-stream": {}},
                             "description": "`progress` events with the run as JSON at each "
                                            "change, then one `end` event"}})
async def run_events(who: Caller, run_id: RowId, request: Request) -> StreamingResponse:
    """Server-Sent Events: the run (status, stage, progress) whenever it changes, ending with
    an `end` event once it has succeeded, failed or been cancelled."""
    await run_in_threadpool(_run, run_id, who)  # 404 before the stream starts
    poll = get_settings().sse_poll_s

    async def stream() -> AsyncIterator[str]:
        last, seq, quiet_since = "", 0, time.monotonic()
        while True:
            run = await run_in_threadpool(_run, run_id, who)
            data = RunOut.of(run).model_dump_json()
            if RunStatus(run.status).terminal:
                yield _event("end", seq + 1, data)
                return
            if data != last:
                seq += 1
                last, quiet_since = data, time.monotonic()
                yield _event("progress", seq, data)
            elif time.monotonic() - quiet_since > KEEPALIVE_S:
                quiet_since = time.monotonic()
                yield ": keep-alive\n\n"
            if await request.is_disconnected():
                return
            await asyncio.sleep(poll)

    return StreamingResponse(stream(), media_type="text/event-stream",
                             headers={"Cache-Control": "no-cache", "X-Accel-Buffering": "no"})


@router.get("/runs/{run_id}/frames", response_model=FramesOut,
            responses={409: {"model": ErrorOut}, 422: {"model": ErrorOut}})
def run_frames(who: Caller, run_id: RowId,
               start: Annotated[int, Query(ge=0)] = 0,
               stop: Annotated[int | None, Query(ge=1)] = None) -> Response:
    """Per-frame results for frames [start, stop) (at most 3600 per request; a succeeded
    run's results never change, so their encoding is cached)."""
    run = _succeeded(_run(run_id, who))
    total = run.num_frames or 0
    stop = min(total, start + MAX_FRAMES_PER_REQUEST) if stop is None else stop
    problems = []
    if start >= total:
        problems.append({"field": "start", "problem": f"must be below {total} (frames)"})
    if stop <= start:
        problems.append({"field": "stop", "problem": "must be greater than start"})
    elif stop > total:
        problems.append({"field": "stop", "problem": f"must be at most {total} (frames)"})
    elif stop - start > MAX_FRAMES_PER_REQUEST:
        problems.append({"field": "stop", "problem": f"at most {MAX_FRAMES_PER_REQUEST} "
                                                     "frames per request; page with start"})
    if problems:
        raise Unprocessable("invalid frame range", problems)

    def encode() -> bytes:
        with reading() as db:
            data = frames.read_frames(db, run.id, run.frame_layout, start, stop)
        fields = {k: np.round(v.astype(np.float64), DECIMALS).tolist() for k, v in data.items()}
        return FramesOut(run_id=run.id, fps=run.fps, num_frames=total, start=start, stop=stop,
                         fields=fields).model_dump_json().encode()

    return json_response(RESULTS.get_or_make(("frames", run.id, start, stop), encode))


@router.get("/runs/{run_id}/metrics", response_model=MetricsOut,
            responses={409: {"model": ErrorOut}})
def run_metrics(who: Caller, run_id: RowId) -> Response:
    run = _succeeded(_run(run_id, who))

    def encode() -> bytes:
        with reading() as db:
            row = db.get(RunMetrics, run.id)
        return MetricsOut(run_id=run.id, model_version=run.model_version,
                          metrics=row.metrics if row else {},
                          timings=dict(run.timings or {})).model_dump_json().encode()

    return json_response(RESULTS.get_or_make(("metrics", run.id), encode))


@router.get("/runs/{run_id}/artifacts", response_model=list[ArtifactOut])
def run_artifacts(who: Caller, run_id: RowId) -> list[ArtifactOut]:
    run = _run(run_id, who)
    with reading() as db:
        return [ArtifactOut.of(a) for a in runs.artifacts(db, run.id)]


def _artifact_response(who: Principal, run_id: int, name: str,
                       range_header: str | None) -> StreamingResponse:
    run = _run(run_id, who)
    with reading() as db:
        art = runs.artifact(db, run.id, name)
    if art is None:
        if run.status != RunStatus.succeeded.value:
            _succeeded(run)
        raise HTTPException(status.HTTP_404_NOT_FOUND, f"run {run_id} has no artifact {name!r}")
    return blob_response(open_blob_store(), art.blob_key, range_header, art.content_type,
                         f"run-{run.id}-{art.name}")


@router.get("/runs/{run_id}/result.npz", response_class=StreamingResponse,
            responses={200: {"content": {"application/octet-stream": {}}},
                       206: {"description": "the requested byte range"}})
def run_result(who: Caller, run_id: RowId,
               range: Annotated[str | None, Header()] = None) -> StreamingResponse:
    """All per-frame results as one .npz (HTTP range requests supported)."""
    return _artifact_response(who, run_id, RESULT_NAME, range)


@router.get("/runs/{run_id}/export.{fmt}",
            responses={200: {"content": {t: {} for t in set(MEDIA_TYPES.values())}},
                       404: {"model": ErrorOut}, 409: {"model": ErrorOut}})
async def run_export(who: Caller, run_id: RowId, fmt: str) -> Response:
    """The run's results in a lab format: c3d (joint centres, GRF, events), trc (joint
    centres), mot (joint angles and GRF), bvh (SMPL hierarchy), csv (tidy per-frame table)."""
    if fmt.lower() not in FORMATS:
        raise HTTPException(status.HTTP_404_NOT_FOUND,
                            f"no export format {fmt!r}; one of {', '.join(FORMATS)}")
    run = _succeeded(_run(run_id, who))
    with reading() as db:
        art = runs.artifact(db, run.id, RESULT_NAME)
        session = db.get(SessionRecord, run.session_id)
        subject = db.get(Subject, session.subject_id) if session and session.subject_id else None
        size = SubjectSize(subject.height_m, subject.mass_kg) if subject else None
    if art is None:
        raise HTTPException(status.HTTP_404_NOT_FOUND, f"run {run_id} has no result archive")

    def build() -> bytes:
        arrays = Result.load(open_blob_store().read_bytes(art.blob_key))
        return export(arrays, fmt.lower(), size, name=f"run-{run.id}")

    data = await run_in_threadpool(build)
    return Response(data, media_type=MEDIA_TYPES[fmt.lower()], headers={
        "Content-Disposition": f'attachment; filename="run-{run.id}.{fmt.lower()}"'})


@router.get("/runs/{run_id}/artifacts/{name}", response_class=StreamingResponse)
def run_artifact(who: Caller, run_id: RowId, name: str,
                 range: Annotated[str | None, Header()] = None) -> StreamingResponse:
    """One artifact (video, export, result archive); HTTP range requests supported."""
    return _artifact_response(who, run_id, name, range)
