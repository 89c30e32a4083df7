"""Run one queued run: claim it, process its session with services.pipeline, store the
results and hand the run to the render queue; then, as a task of its own, render the stored
result into the preview video and finish the run."""

from __future__ import annotations

import logging
import tempfile
import time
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


def execute(run_id: int) -> Report:
    """Process one run to an end state. Raises TransientFailure (run requeued) for errors
    worth a retry; everything else ends as a failed run with a readable error."""
    from services import pipeline
    from services.sensors.format import SessionInvalid

    s = get_settings()
    try:
        got = claim_when_free(run_id)
    except TRANSIENT as e:
        raise TransientFailure(e) from e
    if got is None:
        return Report(run_id, "skipped", "finished, cancelled or gone")
    if isinstance(got, Busy):
        return Report(run_id, "busy", f"held by {got.worker_host}")
    if isinstance(got, HandedOff):  # stored already (a redelivery): make sure it is queued
        return _dispatch(run_id, got.stage)
    claim = got
    tracker: RunTracker | None = None
    try:
        with RunTracker(claim, s.heartbeat_s) as tracker:  # heartbeats until stored
            with open_blob_store().local_path(claim.blob_key, suffix=f".{claim.format}") as path:
                result = pipeline.process(path, on_progress=tracker.progress,
                                          cancelled=tracker.cancelled)
            if not _store(claim, result):
                return Report(run_id, "cancelled", "no longer this worker's run")
        return _dispatch(run_id, RENDER_STAGE, claim.budget_s)
    except TransientFailure:  # queueing the render stage failed: retried, then re-dispatched
        raise
    except pipeline.PipelineCancelled:
        return Report(run_id, "cancelled")
    except SessionInvalid as e:
        _fail(claim, "the session cannot be processed: " + "; ".join(
            f"{p.field}: {p.problem}" for p in e.problems), tracker)
        return Report(run_id, "failed", "invalid session")
    except TRANSIENT as e:
        log.warning("run %s: transient error, will retry", run_id, exc_info=True)
        try:
            with transaction() as db:
                runs.release(db, claim, f"retrying after a transient error: {e}")
        except TRANSIENT:
            pass  # the next claim by this process takes the run over
        raise TransientFailure(e) from e
    except SoftTimeLimitExceeded as e:
        stage = tracker.stage if tracker else None
        _fail(claim, f"stopped: processing exceeded its time limit of {claim.budget_s:.0f} s"
              + (f" in stage {stage}" if stage else ""), tracker)
        return Report(run_id, "failed", str(e))
    except Exception as e:
        log.exception("run %s failed", run_id)
        stage = tracker.stage if tracker else None
        _fail(claim, f"processing failed{f' in stage {stage}' if stage else ''}: "
              f"{type(e).__name__}: {e}", tracker)
        return Report(run_id, "failed", f"{type(e).__name__}: {e}")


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


def execute_render(run_id: int) -> Report:
    """Run the render stage of a handed-off run to an end state (as `execute` does)."""
    from services import pipeline

    s = get_settings()
    try:
        got = claim_when_free(run_id, stage=RENDER_STAGE)
    except TRANSIENT as e:
        raise TransientFailure(e) from e
    if got is None:
        _discard_if_cancelled(run_id)
        return Report(run_id, "skipped", "finished, cancelled, gone or not at the render stage")
    if isinstance(got, Busy | HandedOff):
        return Report(run_id, "busy", f"held by {getattr(got, 'worker_host', None)}")
    claim = got
    tracker: RunTracker | None = None
    try:
        with RunTracker(claim, s.heartbeat_s) as tracker:
            if not _render(claim, tracker):
                _discard_if_cancelled(run_id)
                return Report(run_id, "cancelled", "no longer this worker's run")
        return Report(run_id, "succeeded")
    except pipeline.PipelineCancelled:
        _discard_if_cancelled(run_id)
        return Report(run_id, "cancelled")
    except TRANSIENT as e:
        log.warning("run %s: transient error in rendering, will retry", run_id, exc_info=True)
        try:
            with transaction() as db:
                runs.release(db, claim, f"retrying after a transient error: {e}")
        except TRANSIENT:
            pass
        raise TransientFailure(e) from e
    except SoftTimeLimitExceeded as e:
        _fail(claim, f"stopped: processing exceeded its time limit of {claim.budget_s:.0f} s "
              f"in stage {RENDER_STAGE}", tracker)
        return Report(run_id, "failed", str(e))
    except Exception as e:
        log.exception("run %s: rendering failed", run_id)
        _fail(claim, f"processing failed in stage {RENDER_STAGE}: {type(e).__name__}: {e}",
              tracker)
        return Report(run_id, "failed", f"{type(e).__name__}: {e}")


def give_up(run_id: int, cause: str) -> None:
    """Fail a run whose retries are exhausted (whoever holds it)."""
    with transaction() as db:
        run = db.get(runs.Run, run_id)
        if run is not None and not runs.RunStatus(run.status).terminal:
            run.status = runs.RunStatus.failed.value
            run.finished_at = runs.utcnow()
            run.error = f"gave up after repeated transient errors: {cause}"
