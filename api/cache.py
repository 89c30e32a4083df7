"""Encoded responses that never change: the results of a succeeded run (its frames and
metrics are written before it succeeds and never after), kept in memory by least recent use
within a byte budget. Ownership is still checked on every request; only the reading and the
JSON encoding are skipped."""

from __future__ import annotations

import threading
from collections import OrderedDict
from collections.abc import Callable, Hashable

from fastapi.responses import Response

MAX_BYTES = 64 * 2**20  # a 3600-frame page is ~9 MB of JSON


class ResultCache:
    """Thread-safe LRU of encoded bodies, bounded by their total size."""

    def __init__(self, max_bytes: int = MAX_BYTES) -> None:
        if max_bytes < 0:
            raise ValueError(f"max_bytes={max_bytes} must not be negative")
        self.max_bytes = max_bytes
        self._bodies: OrderedDict[Hashable, bytes] = OrderedDict()
        self._size = 0
        self._lock = threading.Lock()

    def get_or_make(self, key: Hashable, make: Callable[[], bytes]) -> bytes:
        """The body cached under `key`, else `make()`'s (kept when it fits the budget)."""
        with self._lock:
            body = self._bodies.get(key)
            if body is not None:
                self._bodies.move_to_end(key)
                return body
        body = make()  # outside the lock: two requests may both encode, both get the same
        if len(body) > self.max_bytes:
            return body
        with self._lock:
            if key not in self._bodies:
                self._bodies[key] = body
                self._size += len(body)
                while self._size > self.max_bytes:
                    _, old = self._bodies.popitem(last=False)
                    self._size -= len(old)
        return body

    @property
    def size(self) -> int:
        return self._size

    def clear(self) -> None:
        with self._lock:
            self._bodies.clear()
            self._size = 0


RESULTS = ResultCache()


def json_response(body: bytes) -> Response:
    return Response(body, media_type="application/json")
