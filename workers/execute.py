"""Run one queued run: claim it, process its session with services.pipeline, store the
outcome."""

from __future__ import annotations

import logging
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from celery.exceptions import SoftTimeLimitExceeded
from sqlalchemy.exc import InterfaceError, OperationalError

from services.settings import get_settings
from services.store import frames, runs
from services.store.blobs import BlobStoreUnavailable, open_blob_store
from services.store.db import transaction
from services.store.runs import Busy, Claim, Outcome
from workers.progress import RunTracker

log = logging.getLogger(__name__)

# Errors worth another try: the database, broker or blob store was unreachable.
TRANSIENT: tuple[type[BaseException], ...] = (OperationalError, InterfaceError,
                                              BlobStoreUnavailable, ConnectionError,
                                              TimeoutError)
RESULT_NAME = "result.npz"


class TransientFailure(Exception):  # noqa: N818
    """Processing hit a transient error; the run was put back in the queue."""

    def __init__(self, cause: BaseException) -> None:
        self.cause = cause
        super().__init__(f"{type(cause).__name__}: {cause}")


@dataclass(frozen=True)
class Report:
    run_id: int
    status: str  # succeeded, failed, cancelled, skipped, busy
    detail: str = ""


def claim_when_free(run_id: int) -> Claim | Busy | None:
    """Claim the run; when a live worker holds it, wait (up to the heartbeat timeout) for it
    to finish or fall silent, so a redelivered run is not dropped while its dead worker's
    last heartbeat is still fresh."""
    s = get_settings()
    worker = runs.worker_identity()
    deadline = time.monotonic() + s.heartbeat_timeout_s + 2 * s.heartbeat_s
    while True:
        with transaction() as db:
            got = runs.claim(db, run_id, worker, s.heartbeat_timeout_s, s.max_attempts)
        if not isinstance(got, Busy) or time.monotonic() > deadline:
            return got
        time.sleep(min(s.heartbeat_s, 1.0))


def _artifact(claim: Claim, result: Any) -> dict[str, Any]:
    blobs = open_blob_store()
    key = f"orgs/{claim.organization_id}/runs/{claim.run_id}/{RESULT_NAME}"
    with tempfile.TemporaryDirectory() as tmp:
        path = result.save(Path(tmp) / RESULT_NAME)
        size = blobs.put_file(key, path, "application/octet-stream")
    return {"name": RESULT_NAME, "kind": "result", "blob_key": key, "size_bytes": size,
            "content_type": "application/octet-stream"}


def _store(claim: Claim, result: Any) -> bool:
    arrays, num_frames = frames.frame_arrays(result.arrays)
    fps = result.arrays.get("fps")
    outcome = Outcome(model_version=result.model_version,
                      fps=None if fps is None else round(float(fps), 6),
                      num_frames=num_frames,
                      frame_layout=frames.layout(arrays), timings=dict(result.timings),
                      metrics=_jsonable(result.metrics), artifacts=[_artifact(claim, result)])
    with transaction() as db:
        done = runs.complete(db, claim, outcome,
                             lambda d: frames.replace_frames(d, claim.run_id, arrays))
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
    claim = got
    tracker: RunTracker | None = None
    try:
        with RunTracker(claim, s.heartbeat_s) as tracker:  # heartbeats until stored
            with open_blob_store().local_path(claim.blob_key, suffix=f".{claim.format}") as path:
                result = pipeline.process(path, on_progress=tracker.progress,
                                          cancelled=tracker.cancelled)
            if not _store(claim, result):
                return Report(run_id, "cancelled", "no longer this worker's run")
        return Report(run_id, "succeeded")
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


def give_up(run_id: int, cause: str) -> None:
    """Fail a run whose retries are exhausted (whoever holds it)."""
    with transaction() as db:
        run = db.get(runs.Run, run_id)
        if run is not None and not runs.RunStatus(run.status).terminal:
            run.status = runs.RunStatus.failed.value
            run.finished_at = runs.utcnow()
            run.error = f"gave up after repeated transient errors: {cause}"
