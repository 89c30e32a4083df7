"""Publishing a new run's task from the API without ever hanging a request on the broker: the
send runs in a small pool of its own and the request waits at most GRIP_PUBLISH_WAIT_S for it.
A run whose task did not get through (broker down, stalled, or slower than that) stays in the
outbox (`published_at` unset), and the watchdog sends it once the broker answers again."""

from __future__ import annotations

import logging
import threading
from concurrent.futures import ThreadPoolExecutor
from concurrent.futures import TimeoutError as WaitTimeout

from services.settings import get_settings
from services.store import outbox
from services.store.db import reading, transaction
from services.store.models import Run

log = logging.getLogger(__name__)
SENDERS = 4  # concurrent sends; more than this in flight means the broker is stuck


class Publisher:
    def __init__(self, senders: int = SENDERS) -> None:
        self.senders = senders
        self._pool: ThreadPoolExecutor | None = None
        self._lock = threading.Lock()
        self._slots = threading.BoundedSemaphore(senders)

    def _executor(self) -> ThreadPoolExecutor:
        with self._lock:
            if self._pool is None:
                self._pool = ThreadPoolExecutor(self.senders, thread_name_prefix="grip-publish")
            return self._pool

    def publish(self, run: Run) -> bool:
        """Send the run's task and record it; False when it was left to the outbox."""
        from api.readiness import READINESS

        outbox.inject_fault(outbox.AFTER_COMMIT)
        if not self._admitted(run):
            log.info("run %s: its organization is at its quota; it waits in the outbox", run.id)
            return False
        if not READINESS.up("broker") or not self._slots.acquire(blocking=False):
            log.warning("run %s: broker unavailable, left to the outbox", run.id)
            return False
        try:
            future = self._executor().submit(self._send, run.id, run.task_id, run.budget_s)
        except RuntimeError:  # the pool is shutting down (the process is stopping)
            self._slots.release()
            return False
        try:
            return future.result(timeout=get_settings().publish_wait_s)
        except WaitTimeout:
            log.warning("run %s: the broker did not answer in time, left to the outbox", run.id)
        except Exception as e:
            log.warning("run %s: publishing failed (%s), left to the outbox", run.id, e)
        return False

    @staticmethod
    def _admitted(run: Run) -> bool:
        """The organization's quota of runs in flight (GRIP_TENANT_MAX_IN_FLIGHT) has room."""
        quota = get_settings().tenant_max_in_flight
        if quota <= 0:
            return True
        with reading() as db:
            return bool(outbox.admit(db, [run], quota))

    def _send(self, run_id: int, task_id: str, budget_s: float) -> bool:
        from workers.celery_app import enqueue_run

        try:
            enqueue_run(run_id, task_id, budget_s)
            with transaction() as db:
                outbox.mark_published(db, [run_id])
            return True
        finally:
            self._slots.release()

    def shutdown(self) -> None:
        with self._lock:
            pool, self._pool = self._pool, None
        if pool is not None:
            pool.shutdown(wait=False)


PUBLISHER = Publisher()
