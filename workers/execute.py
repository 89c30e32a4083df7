"""Run one queued run: claim it, process its session with services.pipeline, store the
results and hand the run to the render queue; then, as a task of its own, render the stored
result into the preview video and finish the run."""

from __future__ import annotations

import logging
import tempfile
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from celery.exceptions import SoftTimeLimitExceeded
from kombu.exceptions import OperationalError as BrokerUnavailable
from sqlalchemy.exc import InterfaceError, OperationalError

from services.result import RESULT_NAME, Result
from services.settings import get_settings
from services.store import frames, outbox, runs
from services.store.blobs import BlobStoreUnavailable, open_blob_store
from services.store.db import transaction
from services.store.runs import Busy, Claim, HandedOff, Outcome
from workers.celery_app import RENDER_STAGE, enqueue_stage
from workers.progress import RunTracker

log = logging.getLogger(__name__)

# Errors worth another try: the database, broker or blob store was unreachable.
TRANSIENT: tuple[type[BaseException], ...] = (OperationalError, InterfaceError,
                                              BlobStoreUnavailable, BrokerUnavailable,
                                              ConnectionError, TimeoutError)
VIDEO_NAME = "preview.mp4"


class TransientFailure(Exception):  # noqa: N818
    """Processing hit a transient error; the run was put back in the queue."""

    def __init__(self, cause: BaseException) -> None:
        self.cause = cause
        super().__init__(f"{type(cause).__name__}: {cause}")


@dataclass(frozen=True)
class Report:
    run_id: int
    status: str  # succeeded, failed, cancelled, skipped, busy, handed off
    detail: str = ""


def claim_when_free(run_id: int, stage: str | None = None) -> Claim | Busy | HandedOff | None:
    """Claim the run (for processing, or for the handed-off `stage`); when a live worker
    holds it, wait (up to the heartbeat timeout) for it to finish or fall silent, so a
    redelivered run is not dropped while its dead worker's last heartbeat is still fresh."""
    s = get_settings()
    worker = runs.worker_identity()
    deadline = time.monotonic() + s.heartbeat_timeout_s + 2 * s.heartbeat_s
    while True:
        with transaction() as db:
            got = runs.claim(db, run_id, worker, s.heartbeat_timeout_s, s.max_attempts,
                             stage=stage)
        if not isinstance(got, Busy) or time.monotonic() > deadline:
            return got
        time.sleep(min(s.heartbeat_s, 1.0))


def blob_key(claim: Claim, name: str) -> str:
    """Where the run's artifact `name` is stored."""
    return f"orgs/{claim.organization_id}/runs/{claim.run_id}/{name}"


def _artifact(claim: Claim, result: Any) -> dict[str, Any]:
    blobs = open_blob_store()
    key = blob_key(claim, RESULT_NAME)
    with tempfile.TemporaryDirectory() as tmp:
        path = result.save(Path(tmp) / RESULT_NAME)
        size = blobs.put_file(key, path, "application/octet-stream")
    return {"name": RESULT_NAME, "kind": "result", "blob_key": key, "size_bytes": size,
            "content_type": "application/octet-stream"}


def _store(claim: Claim, result: Any) -> bool:
    """Store frames, metrics and the result archive; hand the run to the render stage."""
    from services import pipeline

    arrays = result.arrays.frames()
    outcome = Outcome(model_version=result.model_version,
                      fps=round(result.arrays.rate_hz, 6),
                      num_frames=result.arrays.num_frames,
                      frame_layout=frames.layout(arrays), timings=dict(result.timings),
                      metrics=_jsonable(result.metrics), artifacts=[_artifact(claim, result)])
    with transaction() as db:
        done = runs.hand_off(db, claim, outcome,
                             lambda d: frames.replace_frames(d, claim.run_id, arrays),
                             stage=RENDER_STAGE, progress=pipeline.stage_start(RENDER_STAGE))
        if not done:
            db.rollback()
    return done


def _jsonable(value: Any) -> Any:
    """Metrics as plain JSON (numpy scalars and arrays become numbers and lists)."""
    import numpy as np

    if isinstance(value, dict):
        return {str(k): _jsonable(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_jsonable(v) for v in value]
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, np.generic):
        return value.item()
    return value


def _fail(claim: Claim, message: str, tracker: RunTracker | None) -> None:
    with transaction() as db:
        runs.fail(db, claim, message, tracker.timings if tracker else None)


def _dispatch(run_id: int, stage: str, budget_s: float | None = None) -> Report:
    """Send a handed-off run to its stage's queue (a duplicate is harmless: the second task
    finds the run taken or finished)."""
    try:
        if budget_s is None:
            with transaction() as db:
                budget_s = db.get(runs.Run, run_id).budget_s
        enqueue_stage(run_id, stage, budget_s)
        with transaction() as db:  # sent: the watchdog need not send it again
            outbox.mark_published(db, [run_id])
    except TRANSIENT as e:
        raise TransientFailure(e) from e
    return Report(run_id, "handed off", f"queued for stage {stage}")


def _discard_if_cancelled(run_id: int) -> None:
    """Remove what a run cancelled after its results were stored left behind."""
    try:
        with transaction() as db:
            keys = runs.discard_results(db, run_id)
        blobs = open_blob_store() if keys else None
        for key in keys:
            blobs.delete(key)
    except Exception:  # the run stays cancelled either way; the leftovers are only space
        log.warning("run %s: removing a cancelled run's results failed", run_id, exc_info=True)


def _render(claim: Claim, tracker: RunTracker) -> bool:
    """Render the stored result into the preview video, store it, finish the run."""
    from services import pipeline

    tracker.progress(RENDER_STAGE, pipeline.stage_start(RENDER_STAGE))
    blobs = open_blob_store()
    with blobs.local_path(blob_key(claim, RESULT_NAME), suffix=".npz") as path:
        arrays = Result.load(path)
    key = blob_key(claim, VIDEO_NAME)
    with tempfile.TemporaryDirectory() as tmp:
        video = Path(tmp) / VIDEO_NAME
        timing = pipeline.render_result(arrays, video, on_progress=tracker.progress,
                                        cancelled=tracker.cancelled)
        size = blobs.put_file(key, video, "video/mp4")
    artifact = {"name": VIDEO_NAME, "kind": "video", "blob_key": key, "size_bytes": size,
                "content_type": "video/mp4"}
    with transaction() as db:
        done = runs.complete_stage(db, claim, timing, [artifact])
        if not done:
            db.rollback()
    return done


@dataclass(frozen=True)
class _Queue:
    """What one queue's task does with a run it claimed; `run` drives both queues."""

    stage: str | None  # the stage the task claims (None: a queued run, for processing)
    work: Callable[[Claim, RunTracker], bool]  # stores its results; False: not ours any more
    then: Callable[[Claim], Report]  # after the work was stored
    gone: str  # the detail of a skipped run
    transient_log: str
    failed_log: str
    tidy: Callable[[int], None] | None = None  # after a cancel or a skip


def _process(claim: Claim, tracker: RunTracker) -> bool:
    from services import pipeline

    with open_blob_store().local_path(claim.blob_key, suffix=f".{claim.format}") as path:
        result = pipeline.process(path, on_progress=tracker.progress,
                                  cancelled=tracker.cancelled)
    return _store(claim, result)


def _tidy(q: _Queue, run_id: int) -> None:
    if q.tidy is not None:
        q.tidy(run_id)


def _claimed(run_id: int, q: _Queue) -> Claim | Report:
    """The claim, or the report for a run this task does not work."""
    try:
        got = claim_when_free(run_id, stage=q.stage)
    except TRANSIENT as e:
        raise TransientFailure(e) from e
    if got is None:
        _tidy(q, run_id)
        return Report(run_id, "skipped", q.gone)
    if isinstance(got, HandedOff) and q.stage is None:  # stored already (a redelivery)
        return _dispatch(run_id, got.stage)  # make sure it is queued
    if isinstance(got, Busy | HandedOff):
        return Report(run_id, "busy", f"held by {getattr(got, 'worker_host', None)}")
    return got


def _run(run_id: int, q: _Queue) -> Report:
    """Claim the run and work it to an end state. Raises TransientFailure (run requeued) for
    errors worth a retry; everything else ends as a failed run with a readable error."""
    from services import pipeline
    from services.sensors.format import SessionInvalid

    claim = _claimed(run_id, q)
    if isinstance(claim, Report):
        return claim
    tracker: RunTracker | None = None
    try:
        with RunTracker(claim, get_settings().heartbeat_s) as tracker:  # heartbeats until stored
            if not q.work(claim, tracker):
                _tidy(q, run_id)
                return Report(run_id, "cancelled", "no longer this worker's run")
        return q.then(claim)
    except TransientFailure:  # queueing the next stage failed: retried, then re-dispatched
        raise
    except pipeline.PipelineCancelled:
        _tidy(q, run_id)
        return Report(run_id, "cancelled")
    except SessionInvalid as e:
        _fail(claim, "the session cannot be processed: " + "; ".join(
            f"{p.field}: {p.problem}" for p in e.problems), tracker)
        return Report(run_id, "failed", "invalid session")
    except TRANSIENT as e:
        log.warning(q.transient_log, run_id, exc_info=True)
        try:
            with transaction() as db:
                runs.release(db, claim, f"retrying after a transient error: {e}")
        except TRANSIENT:
            pass  # the next claim by this process takes the run over
        raise TransientFailure(e) from e
    except SoftTimeLimitExceeded as e:
        stage = q.stage or (tracker.stage if tracker else None)
        _fail(claim, f"stopped: processing exceeded its time limit of {claim.budget_s:.0f} s"
              + (f" in stage {stage}" if stage else ""), tracker)
        return Report(run_id, "failed", str(e))
    except Exception as e:
        log.exception(q.failed_log, run_id)
        stage = q.stage or (tracker.stage if tracker else None)
        _fail(claim, f"processing failed{f' in stage {stage}' if stage else ''}: "
              f"{type(e).__name__}: {e}", tracker)
        return Report(run_id, "failed", f"{type(e).__name__}: {e}")


PROCESS = _Queue(
    stage=None, work=_process,
    then=lambda claim: _dispatch(claim.run_id, RENDER_STAGE, claim.budget_s),
    gone="finished, cancelled or gone",
    transient_log="run %s: transient error, will retry", failed_log="run %s failed")
RENDER = _Queue(
    stage=RENDER_STAGE, work=_render,
    then=lambda claim: Report(claim.run_id, "succeeded"),
    gone="finished, cancelled, gone or not at the render stage",
    transient_log="run %s: transient error in rendering, will retry",
    failed_log="run %s: rendering failed", tidy=_discard_if_cancelled)


def execute(run_id: int) -> Report:
    """Process one queued run, store its results and hand it to the render queue."""
    return _run(run_id, PROCESS)


def execute_render(run_id: int) -> Report:
    """Run the render stage of a handed-off run to an end state (as `execute` does)."""
    return _run(run_id, RENDER)


def give_up(run_id: int, cause: str) -> None:
    """Fail a run whose retries are exhausted (whoever holds it)."""
    with transaction() as db:
        run = db.get(runs.Run, run_id)
        if run is not None and not runs.RunStatus(run.status).terminal:
            run.status = runs.RunStatus.failed.value
            run.finished_at = runs.utcnow()
            run.error = f"gave up after repeated transient errors: {cause}"
