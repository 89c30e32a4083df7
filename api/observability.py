"""Prometheus metrics: request counts and latencies by route, runs by status, and where runs
spend their time (api/run_metrics.py). /metrics needs a bearer key (its organization's runs)
or GRIP_METRICS_TOKEN (every organization's, and the deployment's run timings)."""

from __future__ import annotations

import hmac
import time
from collections.abc import Iterator
from typing import Annotated

from fastapi import FastAPI, Header, Request, Response
from fastapi.concurrency import run_in_threadpool
from prometheus_client import (
    CONTENT_TYPE_LATEST,
    CollectorRegistry,
    Counter,
    Histogram,
    generate_latest,
)
from prometheus_client.core import GaugeMetricFamily
from prometheus_client.registry import Collector
from starlette.types import Message, Receive, Scope, Send

from api.deps import principal
from api.http_middleware import HttpMiddleware
from api.run_metrics import RunTimings
from api.schemas import API
from services.settings import get_settings
from services.store import run_stats
from services.store.db import reading
from services.store.models import RunStatus

REGISTRY = CollectorRegistry()
REQUESTS = Counter("grip_http_requests_total", "HTTP requests", ["method", "route", "status"],
                   registry=REGISTRY)
LATENCY = Histogram("grip_http_request_seconds", "HTTP request latency", ["method", "route"],
                    buckets=(0.005, 0.01, 0.025, 0.05, 0.1, 0.25, 0.5, 1, 2.5, 5, 10),
                    registry=REGISTRY)
UPLOAD_BYTES = Counter("grip_upload_bytes_total", "bytes of accepted uploads",
                       registry=REGISTRY)


class RunCollector(Collector):
    """Runs per status, read from the database at scrape time (all workers' view): of one
    organization, or of all (`organization_id` None, for the metrics token)."""

    def __init__(self, organization_id: int | None) -> None:
        self.organization_id = organization_id

    def collect(self) -> Iterator[GaugeMetricFamily]:
        g = GaugeMetricFamily("grip_runs", "runs by status", labels=["status"])
        try:
            with reading() as db:
                counts = run_stats.status_counts(db, self.organization_id)
        except Exception:  # the database being down is /readyz's business
            return
        for s in RunStatus:
            g.add_metric([s.value], counts.get(s.value, 0))
        yield g


# the deployment's run timings: one instance, so finished runs are folded in once per process
_TIMINGS = RunTimings()


def runs_exposition(organization_id: int | None) -> bytes:
    """Runs by status of one organization, or (None: the operator's token) of every
    organization plus the deployment's run timings."""
    registry = CollectorRegistry()
    registry.register(RunCollector(organization_id))
    if organization_id is None:
        registry.register(_TIMINGS)
    return generate_latest(registry)


class MeasureRequests(HttpMiddleware):
    """ASGI middleware: count and time each request by method, route template and status."""

    async def http(self, scope: Scope, receive: Receive, send: Send) -> None:
        start = time.perf_counter()
        status = "500"

        async def sending(message: Message) -> None:
            nonlocal status
            if message["type"] == "http.response.start":
                status = str(message["status"])
            await send(message)

        try:
            await self.app(scope, receive, sending)
        finally:
            name = getattr(scope.get("route"), "path", None)
            if name is None:
                name = "unmatched"
            elif scope["path"].startswith(API + "/"):
                name = API + name  # routes of included routers know their path unprefixed
            LATENCY.labels(scope["method"], name).observe(time.perf_counter() - start)
            REQUESTS.labels(scope["method"], name, status).inc()


def install(app: FastAPI) -> None:
    app.add_middleware(MeasureRequests)

    @app.get("/metrics", include_in_schema=False)
    async def metrics(request: Request,
                      authorization: Annotated[str | None, Header()] = None) -> Response:
        """Prometheus metrics, for a bearer key: the runs of its organization; for
        GRIP_METRICS_TOKEN: the runs of every organization."""
        token = get_settings().metrics_token
        if token and authorization and hmac.compare_digest(
                authorization.partition(" ")[2].strip().encode(), token.encode()):
            org = None
        else:
            org = (await principal(request, authorization)).organization_id
        body = generate_latest(REGISTRY) + await run_in_threadpool(runs_exposition, org)
        return Response(body, media_type=CONTENT_TYPE_LATEST)
