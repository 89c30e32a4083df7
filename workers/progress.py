"""Progress, heartbeats and cancellation of the run a worker holds, written to the database."""

from __future__ import annotations

import logging
import threading
import time

from services.store import runs
from services.store.db import reading, transaction
from services.store.runs import Claim

log = logging.getLogger(__name__)
MIN_WRITE_INTERVAL_S = 0.25  # progress is written at most this often (stage changes at once)


class RunTracker:
    """The pipeline's on_progress / cancelled callbacks, plus a heartbeat thread.

    Ownership is lost when the run is cancelled or taken over; `cancelled()` then answers True,
    so the pipeline stops at its next stage boundary.
    """

    def __init__(self, claim: Claim, heartbeat_s: float) -> None:
        self.claim = claim
        self.heartbeat_s = heartbeat_s
        self.stage: str | None = None
        self.progress_value = 0.0
        self.timings: dict[str, float] = dict(claim.timings)  # a handed-off run's earlier stages
        self._stage_started = time.perf_counter()
        self._last_write = 0.0
        self._last_check = 0.0
        self._lost = False
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._beat, name=f"heartbeat-{claim.run_id}",
                                        daemon=True)

    def __enter__(self) -> RunTracker:
        self._thread.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self._stop.set()
        self._thread.join(timeout=5)

    @property
    def lost(self) -> bool:
        return self._lost

    def progress(self, stage: str, fraction: float) -> None:
        """on_progress(stage, overall fraction 0–1)."""
        now = time.perf_counter()
        with self._lock:
            changed = stage != self.stage
            if changed and self.stage is not None:
                self.timings[self.stage] = round(now - self._stage_started, 4)
            if changed:
                self._stage_started = now
            self.stage, self.progress_value = stage, fraction
        if changed or now - self._last_write >= MIN_WRITE_INTERVAL_S:
            self._write()

    def cancelled(self) -> bool:
        """True once the run is no longer this worker's to finish."""
        now = time.perf_counter()
        if not self._lost and now - self._last_check >= MIN_WRITE_INTERVAL_S:
            self._last_check = now
            with reading() as db:
                self._lost = not runs.still_owned(db, self.claim)
        return self._lost

    def _write(self) -> None:
        with self._lock:
            stage, progress, timings = self.stage, self.progress_value, dict(self.timings)
            self._last_write = time.perf_counter()
        with transaction() as db:
            if not runs.heartbeat(db, self.claim, stage, progress, timings):
                self._lost = True

    def _beat(self) -> None:
        while not self._stop.wait(self.heartbeat_s):
            try:
                self._write()
            except Exception:  # the database may be briefly unreachable: beat again later
                log.warning("heartbeat of run %s failed", self.claim.run_id, exc_info=True)
