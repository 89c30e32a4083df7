"""A small HTTP client of the API (httpx), used by `grip demo`, `grip bench api` and tests."""

from __future__ import annotations

import json
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import httpx

API = "/api/v1"
TERMINAL = ("succeeded", "failed", "cancelled")


class ApiError(RuntimeError):
    def __init__(self, response: httpx.Response) -> None:
        self.status_code = response.status_code
        try:
            self.body: Any = response.json()
        except ValueError:
            self.body = response.text
        detail = self.body.get("detail") if isinstance(self.body, dict) else self.body
        super().__init__(f"HTTP {response.status_code} from {response.request.url}: {detail}")


class GripClient:
    """The API at `base_url`, authenticated with `key`."""

    def __init__(self, base_url: str, key: str | None = None, timeout: float = 60.0) -> None:
        headers = {"Authorization": f"Bearer {key}"} if key else {}
        self.base_url = base_url.rstrip("/")
        self.http = httpx.Client(base_url=self.base_url, headers=headers, timeout=timeout)

    def close(self) -> None:
        self.http.close()

    def __enter__(self) -> GripClient:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def _json(self, response: httpx.Response) -> Any:
        if response.status_code >= 400:
            raise ApiError(response)
        return response.json()

    def get(self, path: str, **params: Any) -> Any:
        return self._json(self.http.get(API + path, params=params or None))

    def post(self, path: str, body: Any = None) -> Any:
        return self._json(self.http.post(API + path, json=body))

    def upload(self, path: Path, metadata: dict[str, Any] | None = None
               ) -> tuple[int, dict[str, Any]]:
        """POST a session file; (status code, body): 201 new, 200 already uploaded."""
        with open(path, "rb") as f:
            data = {"metadata": json.dumps(metadata)} if metadata else None
            r = self.http.post(f"{API}/sessions", files={"file": (path.name, f)}, data=data)
        return r.status_code, self._json(r)

    def events(self, run_id: int, timeout: float = 600.0) -> Iterator[tuple[str, dict]]:
        """The run's Server-Sent Events as (event name, run) until the `end` event."""
        with self.http.stream("GET", f"{API}/runs/{run_id}/events",
                              timeout=httpx.Timeout(timeout, connect=10.0)) as r:
            if r.status_code >= 400:
                r.read()
                raise ApiError(r)
            name, data = "message", []
            for line in r.iter_lines():
                if line.startswith("event:"):
                    name = line[6:].strip()
                elif line.startswith("data:"):
                    data.append(line[5:].strip())
                elif not line and data:
                    yield name, json.loads("\n".join(data))
                    if name == "end":
                        return
                    name, data = "message", []

    def wait(self, run_id: int, timeout: float = 600.0,
             on_event: Callable[[str, dict], None] | None = None) -> dict[str, Any]:
        """Follow the run's events until it ends; returns the final run."""
        deadline = time.monotonic() + timeout
        last: dict[str, Any] = {}
        while time.monotonic() < deadline:
            try:
                for name, run in self.events(run_id, timeout=deadline - time.monotonic()):
                    last = run
                    if on_event:
                        on_event(name, run)
                    if name == "end":
                        return run
            except (httpx.TransportError, httpx.StreamError):
                time.sleep(0.5)  # the stream dropped: follow again
        raise TimeoutError(f"run {run_id} did not end within {timeout:.0f} s "
                           f"(last: {last.get('status')}, {last.get('stage')})")

    def download(self, path: str, dest: Path) -> Path:
        dest.parent.mkdir(parents=True, exist_ok=True)
        with self.http.stream("GET", API + path) as r:
            if r.status_code >= 400:
                r.read()
                raise ApiError(r)
            with open(dest, "wb") as f:
                for piece in r.iter_bytes():
                    f.write(piece)
        return dest
