"""`grip bench api`'s open-loop load generator against a local HTTP server: every request
is sent, latencies are kept per path after the warm-up, and failures count as errors."""

from __future__ import annotations

import threading
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer

from services.cli.bench_api import _load


class _Handler(BaseHTTPRequestHandler):
    protocol_version = "HTTP/1.1"
    seen: list[str] = []

    def do_GET(self) -> None:  # noqa: N802 (http.server's name)
        _Handler.seen.append(self.headers["Authorization"])
        body = b"{}"
        self.send_response(200 if self.path == "/ok" else 500)
        self.send_header("Content-Length", str(len(body)))
        self.end_headers()
        self.wfile.write(body)

    def log_message(self, *_: object) -> None:
        pass


def test_the_load_sends_every_request_and_counts_failures() -> None:
    server = ThreadingHTTPServer(("127.0.0.1", 0), _Handler)
    thread = threading.Thread(target=server.serve_forever, daemon=True)
    thread.start()
    try:
        url = f"http://127.0.0.1:{server.server_address[1]}"
        lat = _load(url, "k", ["/ok", "/ok", "/fails"], rate=100.0, duration=0.6, threads=4,
                    warmup=0.3)
    finally:
        server.shutdown()
        server.server_close()
    assert lat.pop("_errors") == [20.0]
    assert len(lat["/ok"]) == 40 and "/fails" not in lat
    assert all(0 <= v < 5 for v in lat["/ok"])
    assert len(_Handler.seen) == 90 and set(_Handler.seen) == {"Bearer k"}  # with warm-up
